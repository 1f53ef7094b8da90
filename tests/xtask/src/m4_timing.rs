//! Prices a sampled instruction mix with the Cortex-M4 instruction timings.
//!
//! The input is the disassembly of an image (`llvm-objdump -d`) and a histogram of sampled
//! addresses ([`crate::m4_cycles`]): each instruction's samples estimate its share of the
//! instructions executed. Each instruction gets a cycle count from the timing tables of the
//! Cortex-M4 Technical Reference Manual (processor instructions: section 3.3, "Cortex-M4
//! instruction set summary"; FPU: section 7.2.3, "FPU instruction set"):
//!
//! | class | cycles |
//! |---|---|
//! | data processing, IT, multiply and MAC (32- and 64-bit, DSP) | 1 |
//! | single load or store (`LDR*`, `STR*`, `VLDR`, `VSTR`) | 2; 1 after another single load or store (their address and data phases pipeline) |
//! | `LDRD`, `STRD` | 3 |
//! | load / store multiple, `PUSH`, `POP`, `VLDM`, `VSTM`, `VPUSH`, `VPOP` | 1 + registers (words); `POP` with `PC` 4 + registers |
//! | branch, call, `BX`: taken | 1 + P (pipeline refill, P = 1..3; 2 assumed) |
//! | conditional branch, `CBZ`, `CBNZ`: not taken | 1 |
//! | `TBB`, `TBH` | 2 + P |
//! | `SDIV`, `UDIV` | 2..12 (early termination; 7 assumed) |
//! | FP add, subtract, multiply, compare, convert, move, `VMRS` | 1 (`VMOV` of two core registers: 2) |
//! | FP multiply-accumulate (`VMLA`, `VMLS`, `VNMLA`, `VNMLS`, `VFMA`...) | 3 |
//! | `VDIV`, `VSQRT` | 14 |
//!
//! How often a conditional branch is taken comes from the samples too: the instruction after
//! a branch runs only when the branch falls through (unless another branch jumps to it), so
//! `1 - samples(next) / samples(branch)`, summed over the branches whose next instruction is
//! no branch target; the others count as taken when they jump backwards (loops) and not
//! taken when forwards.
//!
//! Not modelled: flash wait states (the STM32F4's ART accelerator serves loops from its
//! cache), FPU result-dependency stalls and bus contention. The bounds vary P (1..3), the
//! divide (2..12), the load/store pipelining (all pipelined .. none) and IT folding (0..1).

use std::collections::{BTreeMap, BTreeSet};

/// What an instruction is, for its timing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Kind {
    /// Data processing (move, add, logic, shift, compare, extend, saturate...).
    Alu,
    /// `IT` (if-then).
    It,
    /// Multiply and multiply-accumulate, 32- and 64-bit results, DSP (`SMLABB`, `SMLAD`).
    Mul,
    /// `SDIV`, `UDIV`.
    Div,
    /// Single load (`LDR`, `LDRB`, `LDRSH`...).
    Load,
    /// Single store.
    Store,
    /// `LDRD`, `STRD`.
    Dual,
    /// Load / store multiple, `PUSH`, `POP` (registers transferred).
    Multiple(u8),
    /// `POP` or `LDM` into `PC` (registers transferred).
    PopPc(u8),
    /// Unconditional branch, call, `BX`, `BLX`.
    Branch,
    /// Conditional branch, `CBZ`, `CBNZ` (direct).
    CondBranch,
    /// `TBB`, `TBH`.
    TableBranch,
    /// FP add, subtract, multiply, negate, absolute, compare, convert, move, `VMRS`/`VMSR`.
    FpAlu,
    /// `VMOV` between two core registers and a double register (or two singles).
    FpMove2,
    /// FP multiply-accumulate.
    FpMac,
    /// `VDIV`, `VSQRT`.
    FpDiv,
    /// `VLDR`.
    FpLoad,
    /// `VSTR`.
    FpStore,
    /// `VLDM`, `VSTM`, `VPUSH`, `VPOP` (words transferred).
    FpMultiple(u8),
    /// Barriers, hints, system register moves, breakpoints.
    System,
}

impl Kind {
    /// The row of the report this kind is summed into.
    pub fn group(self) -> &'static str {
        match self {
            Kind::Alu | Kind::It => "data processing, IT",
            Kind::Mul => "multiply, MAC (incl. DSP)",
            Kind::Div => "integer divide",
            Kind::Load | Kind::Dual => "loads (incl. LDRD)",
            Kind::Store => "stores (incl. STRD)",
            Kind::Multiple(_) | Kind::PopPc(_) => "load/store multiple, push/pop",
            Kind::Branch | Kind::CondBranch | Kind::TableBranch => "branches",
            Kind::FpAlu | Kind::FpMove2 => "FP add/mul/cmp/cvt/move",
            Kind::FpMac => "FP multiply-accumulate (VMLA)",
            Kind::FpDiv => "FP divide, square root",
            Kind::FpLoad | Kind::FpStore | Kind::FpMultiple(_) => "FP loads/stores",
            Kind::System => "system, barriers",
        }
    }
}

/// One instruction of the disassembly.
#[derive(Debug, Clone, PartialEq)]
pub struct Insn {
    /// Address.
    pub addr: u32,
    /// The mnemonic as printed (`ldrsh.w`, `vmulne.f32`).
    pub mnemonic: String,
    /// Its timing class; `None` when the mnemonic is not known (reported, priced as 1).
    pub kind: Option<Kind>,
    /// Target of a direct branch.
    pub target: Option<u32>,
    /// The function it belongs to.
    pub function: String,
}

/// The instructions of a disassembly, by address.
#[derive(Debug, Default)]
pub struct Listing {
    /// Code only (data in `.text`, `$d` regions, is left out).
    pub insns: Vec<Insn>,
}

const CONDITIONS: [&str; 16] = [
    "eq", "ne", "cs", "hs", "cc", "lo", "mi", "pl", "vs", "vc", "hi", "ls", "ge", "lt", "gt", "le",
];

/// The kind of a base mnemonic (no condition, flag-setting `s` or width/type suffix).
fn base_kind(base: &str, operands: &str) -> Option<Kind> {
    const ALU: &[&str] = &[
        "mov", "mvn", "add", "addw", "adc", "sub", "subw", "sbc", "rsb", "and", "orr", "orn",
        "eor", "bic", "cmp", "cmn", "tst", "teq", "lsl", "lsr", "asr", "ror", "rrx", "movw",
        "movt", "adr", "ubfx", "sbfx", "bfi", "bfc", "uxtb", "uxth", "sxtb", "sxth", "uxtab",
        "uxtah", "sxtab", "sxtah", "uxtb16", "sxtb16", "rev", "rev16", "revsh", "rbit", "clz",
        "ssat", "usat", "ssat16", "usat16", "sel", "qadd", "qsub", "qdadd", "qdsub", "qadd16",
        "qsub16", "qadd8", "qsub8", "uqadd16", "uqsub16", "uqadd8", "uqsub8", "sadd16", "ssub16",
        "sadd8", "ssub8", "uadd16", "usub16", "uadd8", "usub8", "shadd16", "uhadd16", "pkhbt",
        "pkhtb", "nop",
    ];
    const MUL: &[&str] = &[
        "mul", "mla", "mls", "smull", "umull", "smlal", "umlal", "umaal", "smulbb", "smulbt",
        "smultb", "smultt", "smulwb", "smulwt", "smlabb", "smlabt", "smlatb", "smlatt", "smlawb",
        "smlawt", "smlalbb", "smlalbt", "smlaltb", "smlaltt", "smlad", "smladx", "smlsd", "smlsdx",
        "smlald", "smlsld", "smuad", "smuadx", "smusd", "smusdx", "smmul", "smmulr", "smmla",
        "smmlar", "smmls", "smmlsr", "usad8", "usada8",
    ];
    const LOAD: &[&str] = &[
        "ldr", "ldrb", "ldrh", "ldrsb", "ldrsh", "ldrex", "ldrexb", "ldrexh", "ldrt", "ldrbt",
        "ldrht", "ldrsbt", "ldrsht",
    ];
    const STORE: &[&str] = &[
        "str", "strb", "strh", "strex", "strexb", "strexh", "strt", "strbt", "strht",
    ];
    const FP_ALU: &[&str] = &[
        "vadd", "vsub", "vmul", "vnmul", "vabs", "vneg", "vcmp", "vcmpe", "vcvt", "vcvtr", "vcvtb",
        "vcvtt", "vmrs", "vmsr",
    ];
    const FP_MAC: &[&str] = &[
        "vmla", "vmls", "vnmla", "vnmls", "vfma", "vfms", "vfnma", "vfnms",
    ];
    const SYSTEM: &[&str] = &[
        "dsb", "dmb", "isb", "wfi", "wfe", "sev", "yield", "bkpt", "mrs", "msr", "cpsid", "cpsie",
        "svc", "udf", "clrex",
    ];
    let kind = match base {
        _ if ALU.contains(&base) => Kind::Alu,
        _ if MUL.contains(&base) => Kind::Mul,
        _ if LOAD.contains(&base) => {
            if operands.starts_with("pc,") {
                Kind::PopPc(1)
            } else {
                Kind::Load
            }
        }
        _ if STORE.contains(&base) => Kind::Store,
        _ if FP_ALU.contains(&base) => Kind::FpAlu,
        _ if FP_MAC.contains(&base) => Kind::FpMac,
        _ if SYSTEM.contains(&base) => Kind::System,
        "sdiv" | "udiv" => Kind::Div,
        "ldrd" | "strd" | "ldrexd" | "strexd" => Kind::Dual,
        "b" | "bl" | "bx" | "blx" => Kind::Branch,
        "cbz" | "cbnz" => Kind::CondBranch,
        "tbb" | "tbh" => Kind::TableBranch,
        "vdiv" | "vsqrt" => Kind::FpDiv,
        "vldr" => Kind::FpLoad,
        "vstr" => Kind::FpStore,
        "vmov" => {
            if operands.split(',').count() >= 3 {
                Kind::FpMove2
            } else {
                Kind::FpAlu
            }
        }
        "push" | "pop" | "ldm" | "ldmia" | "ldmfd" | "ldmdb" | "stm" | "stmia" | "stmea"
        | "stmdb" | "stmfd" => {
            let n = register_count(operands);
            let loads = base.starts_with("pop") || base.starts_with("ldm");
            if loads && operands.contains("pc") {
                Kind::PopPc(n)
            } else {
                Kind::Multiple(n)
            }
        }
        "vpush" | "vpop" | "vldm" | "vldmia" | "vldmdb" | "vstm" | "vstmia" | "vstmdb" => {
            Kind::FpMultiple(register_count(operands))
        }
        _ => return None,
    };
    Some(kind)
}

/// `7` of `r7`, `s7`, `d7`.
fn register_number(reg: &str) -> Result<u32, std::num::ParseIntError> {
    reg.trim_start_matches(|c: char| c.is_ascii_alphabetic())
        .parse()
}

/// `s` without a trailing condition code (`addls` -> `add`); `None` if it has none.
fn strip_condition(s: &str) -> Option<&str> {
    CONDITIONS
        .iter()
        .find_map(|c| s.strip_suffix(c))
        .filter(|b| !b.is_empty())
}

/// Words in a register list `{r4, r5, lr}` or `{d8, d9}` / `{s0-s3}` (a double is two).
fn register_count(operands: &str) -> u8 {
    let Some(list) = operands
        .split_once('{')
        .and_then(|(_, rest)| rest.split_once('}'))
        .map(|(list, _)| list)
    else {
        return 1;
    };
    let mut words = 0u32;
    for item in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let per = if item.starts_with('d') { 2 } else { 1 };
        let n = match item.split_once('-') {
            Some((a, b)) => match (register_number(a), register_number(b)) {
                (Ok(a), Ok(b)) if b >= a => b - a + 1,
                _ => 1,
            },
            None => 1,
        };
        words += n * per;
    }
    u8::try_from(words).unwrap_or(u8::MAX)
}

/// The kind of a printed mnemonic (`addls`, `orrsne.w`, `vmovgt.f32`, `ittt`) with the
/// operands (register lists, `pc` destinations, `vmov` forms); `None` if unknown.
pub fn classify(mnemonic: &str, operands: &str) -> Option<Kind> {
    let head = mnemonic.split('.').next().unwrap_or(mnemonic);
    if let Some(rest) = head.strip_prefix("it") {
        if rest.chars().all(|c| c == 't' || c == 'e') {
            return Some(Kind::It);
        }
    }
    let conditional = |k: Kind| {
        if k == Kind::Branch {
            Kind::CondBranch
        } else {
            k
        }
    };
    if let Some(k) = base_kind(head, operands) {
        return Some(k);
    }
    if let Some(k) = strip_condition(head).and_then(|b| base_kind(b, operands)) {
        return Some(conditional(k));
    }
    if let Some(k) = head.strip_suffix('s').and_then(|b| base_kind(b, operands)) {
        return Some(k);
    }
    strip_condition(head)
        .and_then(|b| b.strip_suffix('s'))
        .and_then(|b| base_kind(b, operands))
}

/// Parses `llvm-objdump -d --no-show-raw-insn -C` output.
pub fn parse_listing(text: &str) -> Listing {
    let mut insns = Vec::new();
    let mut function = String::new();
    let mut in_data = false;
    for line in text.lines() {
        // A symbol: `00000400 <__stext>:`; `$d` starts data, `$t` code again.
        if let Some((_, rest)) = line.split_once(" <") {
            if !line.starts_with(' ') {
                if let Some(name) = rest.strip_suffix(">:") {
                    match name {
                        "$d" => in_data = true,
                        "$t" => in_data = false,
                        _ if name.starts_with("$d.") => in_data = true,
                        _ if name.starts_with("$t.") => in_data = false,
                        _ => {
                            in_data = false;
                            function = name.to_string();
                        }
                    }
                    continue;
                }
            }
        }
        if in_data {
            continue;
        }
        let Some((addr, rest)) = line.trim_start().split_once(':') else {
            continue;
        };
        let Ok(addr) = u32::from_str_radix(addr.trim(), 16) else {
            continue;
        };
        let rest = rest.trim();
        // `@ imm = #-14`, `@ 0x440 <$d>`: objdump's comments.
        let text = rest.split_once('@').map_or(rest, |(t, _)| t);
        let mut parts = text.trim().splitn(2, char::is_whitespace);
        let Some(mnemonic) = parts.next().filter(|m| !m.is_empty()) else {
            continue;
        };
        let operands = parts.next().unwrap_or("").trim();
        let kind = classify(mnemonic, operands);
        let target = match kind {
            Some(Kind::Branch | Kind::CondBranch) => operands
                .split(|c: char| c == ',' || c.is_whitespace())
                .find_map(|t| t.strip_prefix("0x"))
                .and_then(|h| u32::from_str_radix(h, 16).ok()),
            _ => None,
        };
        insns.push(Insn {
            addr,
            mnemonic: mnemonic.to_string(),
            kind,
            target,
            function: function.clone(),
        });
    }
    Listing { insns }
}

/// The three readings of the timing tables: lowest, assumed, highest.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Cycles {
    /// Every range at its low end.
    pub min: f64,
    /// The assumed values (P = 2, divide 7, pipelining by adjacency, IT not folded).
    pub typ: f64,
    /// Every range at its high end.
    pub max: f64,
}

impl Cycles {
    const fn flat(c: f64) -> Self {
        Self {
            min: c,
            typ: c,
            max: c,
        }
    }

    fn add_scaled(&mut self, o: Cycles, w: f64) {
        self.min += o.min * w;
        self.typ += o.typ * w;
        self.max += o.max * w;
    }
}

/// Pipeline refill of a taken branch: 1..3 cycles, 2 assumed.
const REFILL: Cycles = Cycles {
    min: 1.0,
    typ: 2.0,
    max: 3.0,
};

fn is_single_transfer(k: Option<Kind>) -> bool {
    matches!(
        k,
        Some(Kind::Load | Kind::Store | Kind::FpLoad | Kind::FpStore)
    )
}

/// Cycles of one execution of `kind`; `taken` is the fraction of executions a conditional
/// branch jumps, `after_transfer` whether the previous instruction is a single load/store.
fn price(kind: Option<Kind>, taken: f64, after_transfer: bool) -> Cycles {
    let refill = |base: f64, frac: f64| Cycles {
        min: base + frac * REFILL.min,
        typ: base + frac * REFILL.typ,
        max: base + frac * REFILL.max,
    };
    match kind {
        None | Some(Kind::Alu | Kind::Mul | Kind::FpAlu | Kind::System) => Cycles::flat(1.0),
        Some(Kind::It) => Cycles {
            min: 0.0,
            typ: 1.0,
            max: 1.0,
        },
        Some(Kind::Div) => Cycles {
            min: 2.0,
            typ: 7.0,
            max: 12.0,
        },
        Some(Kind::Load | Kind::Store | Kind::FpLoad | Kind::FpStore) => Cycles {
            min: 1.0,
            typ: if after_transfer { 1.0 } else { 2.0 },
            max: 2.0,
        },
        Some(Kind::Dual) => Cycles::flat(3.0),
        Some(Kind::Multiple(n) | Kind::FpMultiple(n)) => Cycles::flat(1.0 + f64::from(n)),
        Some(Kind::PopPc(n)) => Cycles::flat(4.0 + f64::from(n)),
        Some(Kind::Branch) => refill(1.0, 1.0),
        Some(Kind::CondBranch) => refill(1.0, taken),
        Some(Kind::TableBranch) => refill(2.0, 1.0),
        Some(Kind::FpMove2) => Cycles::flat(2.0),
        Some(Kind::FpMac) => Cycles::flat(3.0),
        Some(Kind::FpDiv) => Cycles::flat(14.0),
    }
}

/// One row of the mix: samples and cycles of a group (or function).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Share {
    /// Samples landing on its instructions.
    pub samples: u64,
    /// Estimated cycles of those samples (sum over samples of cycles per execution).
    pub cycles: Cycles,
}

/// The priced mix of one run.
#[derive(Debug, Default)]
pub struct Mix {
    /// By [`Kind::group`].
    pub groups: BTreeMap<&'static str, Share>,
    /// By function.
    pub functions: BTreeMap<String, Share>,
    /// Samples on an instruction.
    pub samples: u64,
    /// Samples on no instruction of the listing (data, or outside `.text`).
    pub unmapped: u64,
    /// Mnemonics with no timing class (priced as 1 cycle), with their samples.
    pub unknown: BTreeMap<String, u64>,
    /// Estimated fraction of conditional-branch executions that jump.
    pub taken: f64,
    /// Cycles per instruction over the whole mix.
    pub cpi: Cycles,
}

/// Prices the sampled addresses `samples` (address -> count) against `listing`.
pub fn mix(listing: &Listing, samples: &BTreeMap<u32, u64>) -> Mix {
    let index: BTreeMap<u32, usize> = listing
        .insns
        .iter()
        .enumerate()
        .map(|(i, s)| (s.addr, i))
        .collect();
    let targets: BTreeSet<u32> = listing.insns.iter().filter_map(|s| s.target).collect();
    let count = |addr: u32| samples.get(&addr).copied().unwrap_or(0);

    // How often conditional branches jump: measured where the fall-through instruction is
    // reached by falling through only, by direction elsewhere.
    let (mut executed, mut jumped) = (0.0f64, 0.0f64);
    for (i, s) in listing.insns.iter().enumerate() {
        if s.kind != Some(Kind::CondBranch) {
            continue;
        }
        let n = count(s.addr) as f64;
        if n == 0.0 {
            continue;
        }
        let next = listing.insns.get(i + 1);
        match next {
            Some(f) if !targets.contains(&f.addr) => {
                executed += n;
                jumped += n - count(f.addr) as f64;
            }
            _ => {
                executed += n;
                if s.target.is_some_and(|t| t <= s.addr) {
                    jumped += n;
                }
            }
        }
    }
    let taken = if executed > 0.0 {
        (jumped / executed).clamp(0.0, 1.0)
    } else {
        0.0
    };

    let mut m = Mix {
        taken,
        ..Mix::default()
    };
    for (&addr, &n) in samples {
        let Some(&i) = index.get(&addr) else {
            m.unmapped += n;
            continue;
        };
        let Some(s) = listing.insns.get(i) else {
            continue;
        };
        let before = i.checked_sub(1).and_then(|j| listing.insns.get(j));
        let after_transfer =
            before.is_some_and(|b| is_single_transfer(b.kind)) && !targets.contains(&s.addr);
        let c = price(s.kind, taken, after_transfer);
        let w = n as f64;
        let group = s.kind.map_or("unknown (1 cycle)", Kind::group);
        if s.kind.is_none() {
            *m.unknown.entry(s.mnemonic.clone()).or_default() += n;
        }
        for share in [
            m.groups.entry(group).or_default(),
            m.functions.entry(s.function.clone()).or_default(),
        ] {
            share.samples += n;
            share.cycles.add_scaled(c, w);
        }
        m.samples += n;
        m.cpi.add_scaled(c, w);
    }
    if m.samples > 0 {
        let n = m.samples as f64;
        m.cpi = Cycles {
            min: m.cpi.min / n,
            typ: m.cpi.typ / n,
            max: m.cpi.max / n,
        };
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mnemonics_with_conditions_flags_and_suffixes_are_classified() {
        let cases: &[(&str, &str, Kind)] = &[
            ("add.w", "r0, r1, r2", Kind::Alu),
            ("adds", "r0, #1", Kind::Alu),
            ("orrsne.w", "r0, r1", Kind::Alu),
            ("lsls", "r0, r0, #2", Kind::Alu),
            ("movhs", "r0, r1", Kind::Alu),
            ("teq", "r0, r1", Kind::Alu),
            ("muls", "r0, r1, r0", Kind::Mul),
            ("mls", "r0, r1, r2, r3", Kind::Mul),
            ("smlabb", "r0, r1, r2, r0", Kind::Mul),
            ("udiv", "r0, r1, r2", Kind::Div),
            ("ldrsh.w", "r0, [r1, #2]", Kind::Load),
            ("ldrhhs", "r0, [r1]", Kind::Load),
            ("strbeq.w", "r0, [r1]", Kind::Store),
            ("strd", "r0, r1, [sp]", Kind::Dual),
            ("b", "0x40a <f+0xa>", Kind::Branch),
            ("bl", "0x17316 <main>", Kind::Branch),
            ("bls", "0x40a <f>", Kind::CondBranch),
            ("blt.w", "0x40a <f>", Kind::CondBranch),
            ("beq", "0x412 <f>", Kind::CondBranch),
            ("cbz", "r0, 0x412 <f>", Kind::CondBranch),
            ("ittt", "ne", Kind::It),
            ("ite", "eq", Kind::It),
            ("vmul.f32", "s0, s1, s2", Kind::FpAlu),
            ("vmovgt.f32", "s0, s1", Kind::FpAlu),
            ("vmov", "r0, r1, d0", Kind::FpMove2),
            ("vmla.f32", "s0, s1, s2", Kind::FpMac),
            ("vmls.f32", "s0, s1, s2", Kind::FpMac),
            ("vmlsge.f32", "s0, s1, s2", Kind::FpMac),
            ("vnmls.f32", "s0, s1, s2", Kind::FpMac),
            ("vdivne.f32", "s0, s1, s2", Kind::FpDiv),
            ("vldrls", "s0, [r0]", Kind::FpLoad),
            ("vstr", "s0, [r0]", Kind::FpStore),
            ("vmrs", "APSR_nzcv, fpscr", Kind::FpAlu),
            ("push", "{r4, r5, r7, lr}", Kind::Multiple(4)),
            ("pop.w", "{r4, r5, r6, r7, r8, pc}", Kind::PopPc(6)),
            ("ldr", "pc, [sp], #4", Kind::PopPc(1)),
            ("vpush", "{d8, d9, d10}", Kind::FpMultiple(6)),
            ("vldmia", "r0, {s0-s3}", Kind::FpMultiple(4)),
            ("dsb", "sy", Kind::System),
        ];
        for &(m, ops, want) in cases {
            assert_eq!(classify(m, ops), Some(want), "{m} {ops}");
        }
        assert_eq!(classify("00", ""), None);
        assert_eq!(classify("frobnicate", "r0"), None);
    }

    const LISTING: &str = "
target/x:\tfile format elf32-littlearm

Disassembly of section .text:

00000400 <loop>:
     400:      \tldr\tr2, [r0], #4
     402:      \tldr\tr3, [r1], #4
     404:      \tvmla.f32\ts0, s1, s2
     408:      \tsubs\tr4, #1
     40a:      \tbne\t0x400 <loop>       @ imm = #-14
     40c:      \tbx\tlr
     40e:      \tnop
00000410 <$d>:
     410: \t00 00 00 20\t.word\t0x20000000
00000414 <other>:
     414:      \tsdiv\tr0, r1, r2
";

    #[test]
    fn an_objdump_listing_is_parsed_into_instructions_and_functions() {
        let l = parse_listing(LISTING);
        let addrs: Vec<u32> = l.insns.iter().map(|s| s.addr).collect();
        // The `.word` in the `$d` region is data, not an instruction.
        assert_eq!(
            addrs,
            [0x400, 0x402, 0x404, 0x408, 0x40a, 0x40c, 0x40e, 0x414]
        );
        assert_eq!(l.insns[4].kind, Some(Kind::CondBranch));
        assert_eq!(l.insns[4].target, Some(0x400));
        assert_eq!(l.insns[7].function, "other");
        assert_eq!(l.insns[7].kind, Some(Kind::Div));
    }

    #[test]
    fn a_loop_mix_is_priced_from_the_timing_tables() {
        let l = parse_listing(LISTING);
        // A loop run 10 times (one sample per instruction execution), leaving once: the
        // branch jumps 9 times in 10, so `bx` gets 1 sample.
        let samples: BTreeMap<u32, u64> = [
            (0x400, 10),
            (0x402, 10),
            (0x404, 10),
            (0x408, 10),
            (0x40a, 10),
            (0x40c, 1),
            (0x410, 3),
        ]
        .into_iter()
        .collect();
        let m = mix(&l, &samples);
        assert!((m.taken - 0.9).abs() < 1e-12, "{}", m.taken);
        assert_eq!(m.samples, 51);
        assert_eq!(m.unmapped, 3);
        // Per loop pass with the assumed values: ldr 2 (the first is a branch target, so not
        // pipelined) + ldr 1 (pipelined) + vmla 3 + subs 1 + bne (1 + 0.9 x 2); bx 1 + 2.
        let typ = 10.0 * (2.0 + 1.0 + 3.0 + 1.0 + 2.8) + 3.0;
        assert!((m.cpi.typ - typ / 51.0).abs() < 1e-12, "{:?}", m.cpi);
        let min = 10.0 * (1.0 + 1.0 + 3.0 + 1.0 + 1.9) + 2.0;
        let max = 10.0 * (2.0 + 2.0 + 3.0 + 1.0 + 3.7) + 4.0;
        assert!((m.cpi.min - min / 51.0).abs() < 1e-12, "{:?}", m.cpi);
        assert!((m.cpi.max - max / 51.0).abs() < 1e-12, "{:?}", m.cpi);
        let fp = &m.groups["FP multiply-accumulate (VMLA)"];
        assert_eq!(fp.samples, 10);
        assert!((fp.cycles.typ - 30.0).abs() < 1e-12);
        assert_eq!(m.functions["loop"].samples, 51);
    }

    #[test]
    fn register_lists_count_words() {
        assert_eq!(register_count("{r4, r5, r6, r7, lr}"), 5);
        assert_eq!(register_count("{d8, d9}"), 4);
        assert_eq!(register_count("{s16-s31}"), 16);
        assert_eq!(register_count("r0!, {r2}"), 1);
    }
}
