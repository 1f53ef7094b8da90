// sdftrack.js: a thin wrapper over the raw exports of sdftrack.wasm, shared by the page and
// the Node tests (tests/web/). No dependencies; works in browsers and in Node >= 18.

/** Offsets into a frame record (see wasm/src/session.rs, `field`). */
export const FIELD = Object.freeze({
  INDEX: 0, POSE: 1, SIZE: 5, HAS_GT: 8, GT: 9, IOU: 16, DIST: 17, SUCCESS: 18,
  PRECISION: 19, MEAN_IOU: 20, ROBUSTNESS: 21, EVALUATED: 22, POINTS_USED: 23,
  POINTS_IN_CROP: 24, INVALID: 25, HEALTH: 26, SHAPE_UPDATED: 27, ITERATIONS: 28,
  SDF_LOSS: 29, CHAMFER_LOSS: 30, SCAN_POINTS: 31,
});

/** Preset codes of sdftrack_configure. */
export const PRESETS = Object.freeze({ fast: 0, paper: 1, embedded: 2 });
/** Decoder codes of sdftrack_configure. */
export const PRECISIONS = Object.freeze({ f32: 0, int8: 1 });
/** Health codes of a frame record. */
export const HEALTH = Object.freeze(['ok', 'few points', 'no points', 'lost', 'unexplained']);

const utf8 = new TextDecoder();

/** An error the module reported (its one-line message). */
export class SdftrackError extends Error {
  constructor(message) {
    super(message);
    this.name = 'SdftrackError';
  }
}

/** One instance of the module: a tracklet, a model, a preset, stepped frame by frame. */
export class Sdftrack {
  /** Instantiates the module from a fetch Response (streaming), bytes, or a WebAssembly.Module. */
  static async load(source) {
    let instance;
    if (typeof Response !== 'undefined' && source instanceof Response) {
      if (WebAssembly.instantiateStreaming) {
        ({ instance } = await WebAssembly.instantiateStreaming(source, {}));
      } else {
        ({ instance } = await WebAssembly.instantiate(await source.arrayBuffer(), {}));
      }
    } else if (source instanceof WebAssembly.Module) {
      instance = await WebAssembly.instantiate(source, {});
    } else {
      ({ instance } = await WebAssembly.instantiate(source, {}));
    }
    return new Sdftrack(instance);
  }

  constructor(instance) {
    this.ex = instance.exports;
  }

  /** The last error message ('' when the last call succeeded). */
  lastError() {
    const n = this.ex.sdftrack_error_len();
    return n ? utf8.decode(new Uint8Array(this.ex.memory.buffer, this.ex.sdftrack_error_ptr(), n)) : '';
  }

  #check(rc) {
    if (rc < 0) throw new SdftrackError(this.lastError() || 'sdftrack: unknown error');
    return rc;
  }

  /** Copies `bytes` into a module buffer, runs `f(ptr, len)`, frees the buffer. */
  #withBytes(bytes, f) {
    const u8 = bytes instanceof Uint8Array ? bytes : new Uint8Array(bytes);
    const ptr = this.ex.sdftrack_alloc(u8.length);
    new Uint8Array(this.ex.memory.buffer, ptr, u8.length).set(u8);
    try {
      return f(ptr, u8.length);
    } finally {
      this.ex.sdftrack_free(ptr);
    }
  }

  /** Opens an MCAP tracklet (bytes); returns its number of scans. Throws SdftrackError. */
  open(bytes) {
    return this.#withBytes(bytes, (p, n) => this.#check(this.ex.sdftrack_open(p, n)));
  }

  /** Loads a model blob (bytes) instead of the embedded one; the tracklet starts over. */
  loadModel(bytes) {
    this.#withBytes(bytes, (p, n) => this.#check(this.ex.sdftrack_load_model(p, n)));
  }

  /** Back to the embedded default model. */
  useEmbeddedModel() {
    this.#check(this.ex.sdftrack_use_embedded_model());
  }

  /** preset: 'fast' | 'paper' | 'embedded'; precision: 'f32' | 'int8'. The tracklet starts over. */
  configure(preset, precision) {
    if (!(preset in PRESETS)) throw new SdftrackError(`unknown preset ${preset}`);
    if (!(precision in PRECISIONS)) throw new SdftrackError(`unknown model form ${precision}`);
    this.#check(this.ex.sdftrack_configure(PRESETS[preset], PRECISIONS[precision]));
  }

  /** Starts the tracklet over at frame 0. */
  restart() {
    this.#check(this.ex.sdftrack_restart());
  }

  /** Scans in the open tracklet. */
  frameCount() {
    return this.#check(this.ex.sdftrack_frame_count());
  }

  /** The frame the next step() tracks. */
  nextFrame() {
    return this.#check(this.ex.sdftrack_next_frame());
  }

  /** The module's description of the session (track id, frames, preset, model). */
  info() {
    const n = this.ex.sdftrack_info();
    return JSON.parse(utf8.decode(new Uint8Array(this.ex.memory.buffer, this.ex.sdftrack_info_ptr(), n)));
  }

  #f32(ptr, count) {
    return ptr ? new Float32Array(this.ex.memory.buffer, ptr, count).slice() : new Float32Array(0);
  }

  /**
   * Tracks the next frame. Returns { index, record (Float32Array copy of the frame record),
   * poseBits (Uint32Array: x, y, z, yaw bit patterns), objectPoints (Float32Array xyz) }.
   */
  step() {
    const index = this.#check(this.ex.sdftrack_step());
    const record = this.#f32(this.ex.sdftrack_frame_ptr(), this.ex.sdftrack_frame_len());
    const poseBits = new Uint32Array(record.buffer, FIELD.POSE * 4, 4).slice();
    const objectPoints = this.#f32(this.ex.sdftrack_object_points_ptr(), 3 * this.ex.sdftrack_object_points_len());
    return { index, record, poseBits, objectPoints };
  }

  /** Scan `i`'s points (Float32Array xyz). */
  scanPoints(i) {
    return this.#f32(this.ex.sdftrack_scan_points_ptr(i), 3 * this.ex.sdftrack_scan_points_len(i));
  }

  /**
   * The current shape: { points, normals } (Float32Array xyz each, world frame): points on
   * the decoder's zero level set and the unit gradient there.
   */
  shape(resolution = 24) {
    const n = this.#check(this.ex.sdftrack_shape(resolution));
    return {
      points: this.#f32(this.ex.sdftrack_shape_ptr(), 3 * n),
      normals: this.#f32(this.ex.sdftrack_shape_normals_ptr(), 3 * n),
    };
  }
}
