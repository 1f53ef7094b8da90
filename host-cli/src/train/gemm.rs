//! A bounds-checked wrapper around `matrixmultiply::sgemm`.
//!
//! `sgemm` takes raw pointers and strides; this wrapper checks that every element the call
//! touches lies inside the given slices, so the rest of the trainer stays safe code.

/// A row-major or strided view of a matrix: `(rows, cols, row stride, col stride)`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Shape {
    pub rows: usize,
    pub cols: usize,
    pub rs: usize,
    pub cs: usize,
}

impl Shape {
    /// A dense row-major `rows x cols` matrix.
    pub(crate) const fn rm(rows: usize, cols: usize) -> Self {
        Self {
            rows,
            cols,
            rs: cols,
            cs: 1,
        }
    }

    /// The transpose of this view (no data moves, only the strides swap).
    pub(crate) const fn t(self) -> Self {
        Self {
            rows: self.cols,
            cols: self.rows,
            rs: self.cs,
            cs: self.rs,
        }
    }

    /// One past the largest index the view touches.
    fn extent(&self) -> usize {
        if self.rows == 0 || self.cols == 0 {
            0
        } else {
            (self.rows - 1) * self.rs + (self.cols - 1) * self.cs + 1
        }
    }
}

/// `C = alpha * A B + beta * C`. With `beta == 0` the old contents of `C` are not read.
///
/// Panics if the shapes disagree or a view reaches past its slice: both are bugs in the
/// trainer, never a consequence of user input.
#[allow(clippy::too_many_arguments)] // the BLAS signature: three matrices, their shapes, alpha, beta
pub(crate) fn gemm(
    alpha: f32,
    a: &[f32],
    sa: Shape,
    b: &[f32],
    sb: Shape,
    beta: f32,
    c: &mut [f32],
    sc: Shape,
) {
    assert!(
        sa.cols == sb.rows && sa.rows == sc.rows && sb.cols == sc.cols,
        "gemm shapes {sa:?} x {sb:?} -> {sc:?}"
    );
    assert!(sa.extent() <= a.len() && sb.extent() <= b.len() && sc.extent() <= c.len());
    if sc.rows == 0 || sc.cols == 0 {
        return;
    }
    let s = |v: usize| v as isize;
    // SAFETY: the asserts above keep every element sgemm reads or writes inside `a`, `b`
    // and `c`; `c` is a unique borrow, so it cannot alias `a` or `b`.
    #[allow(unsafe_code)]
    unsafe {
        matrixmultiply::sgemm(
            sa.rows,
            sa.cols,
            sb.cols,
            alpha,
            a.as_ptr(),
            s(sa.rs),
            s(sa.cs),
            b.as_ptr(),
            s(sb.rs),
            s(sb.cs),
            beta,
            c.as_mut_ptr(),
            s(sc.rs),
            s(sc.cs),
        );
    }
}
