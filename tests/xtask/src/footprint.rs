//! Memory footprint of a Cortex-M image, from its ELF section headers.

use anyhow::{Context, Result};
use object::{Object, ObjectSection};
use std::path::Path;

/// Section sizes in bytes.
#[derive(Debug, Default, Clone, Copy)]
pub struct Footprint {
    /// `.vector_table` (flash).
    pub vector_table: u64,
    /// `.text` (flash).
    pub text: u64,
    /// `.rodata` (flash).
    pub rodata: u64,
    /// `.data` (flash image, copied to RAM at reset).
    pub data: u64,
    /// `.bss` (RAM, zeroed at reset).
    pub bss: u64,
}

impl Footprint {
    /// Reads the sizes from an ELF file.
    pub fn of_elf(path: &Path) -> Result<Self> {
        let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let file = object::File::parse(&*bytes)
            .with_context(|| format!("{} is not a readable object file", path.display()))?;
        let mut fp = Self::default();
        for section in file.sections() {
            let slot = match section.name().unwrap_or("") {
                ".vector_table" => &mut fp.vector_table,
                ".text" => &mut fp.text,
                ".rodata" => &mut fp.rodata,
                ".data" => &mut fp.data,
                ".bss" => &mut fp.bss,
                _ => continue,
            };
            *slot += section.size();
        }
        Ok(fp)
    }

    /// Bytes of flash: vector table, code, constants and the initial values of `.data`.
    pub fn flash(&self) -> u64 {
        self.vector_table + self.text + self.rodata + self.data
    }

    /// Bytes of static RAM (the stack comes on top).
    pub fn ram(&self) -> u64 {
        self.data + self.bss
    }
}

impl std::fmt::Display for Footprint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "  .vector_table {:>8} B\n  .text         {:>8} B\n  .rodata       {:>8} B\n  .data         {:>8} B\n  .bss          {:>8} B",
            self.vector_table, self.text, self.rodata, self.data, self.bss
        )?;
        writeln!(
            f,
            "  flash = .vector_table + .text + .rodata + .data = {} B ({:.1} KiB)",
            self.flash(),
            self.flash() as f64 / 1024.0
        )?;
        write!(
            f,
            "  RAM   = .data + .bss = {} B ({:.1} KiB), plus the stack",
            self.ram(),
            self.ram() as f64 / 1024.0
        )
    }
}

/// One image's line of a footprint table.
#[derive(Debug, Clone)]
pub struct FootprintRow {
    /// The image (binary) name.
    pub image: String,
    /// What it holds, in a few words.
    pub what: String,
    /// Its section sizes.
    pub fp: Footprint,
    /// The stack high-water mark in bytes, when measured.
    pub stack: Option<u64>,
}

/// A table of images: flash, static RAM, stack and their sum, in bytes and KiB.
pub fn table(rows: &[FootprintRow]) -> String {
    let kib = |b: u64| format!("{:.1}", b as f64 / 1024.0);
    let mut s = format!(
        "  {:<14} {:>8} {:>8} {:>8} {:>8} {:>10} {:>10} {:>10} {:>11}  holds\n",
        "image",
        ".text",
        ".rodata",
        ".data",
        ".bss",
        "flash KiB",
        "RAM KiB",
        "stack KiB",
        "RAM+stack"
    );
    for r in rows {
        let stack = r.stack.map_or_else(|| "-".to_string(), kib);
        let total = r
            .stack
            .map_or_else(|| "-".to_string(), |st| kib(r.fp.ram() + st));
        s += &format!(
            "  {:<14} {:>8} {:>8} {:>8} {:>8} {:>10} {:>10} {:>10} {:>11}  {}\n",
            r.image,
            r.fp.text,
            r.fp.rodata,
            r.fp.data,
            r.fp.bss,
            kib(r.fp.flash()),
            kib(r.fp.ram()),
            stack,
            total,
            r.what
        );
    }
    s += "  flash = .vector_table + .text + .rodata + .data; RAM = .data + .bss (static); \
          stack = painted high-water mark";
    s
}
