//! Section sizes of a 32-bit little-endian ELF (the firmware), read without binutils.

use std::fmt;

/// Sizes that make up the footprint.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Sections {
    /// Code and read-only data in flash: every allocated, non-writable section
    /// (`.vector_table`, `.text`, `.rodata`, …).
    pub flash_ro: u64,
    /// Initialised data (`.data`: in flash, copied to RAM).
    pub data: u64,
    /// Zeroed and uninitialised RAM (`.bss`, `.uninit`).
    pub bss: u64,
}

impl Sections {
    /// Flash: read-only sections plus the initial image of `.data`.
    pub fn flash(&self) -> u64 {
        self.flash_ro + self.data
    }

    /// Static RAM: `.data` + `.bss` (+ `.uninit`).
    pub fn ram(&self) -> u64 {
        self.data + self.bss
    }
}

/// Why an ELF could not be read.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ElfError(pub &'static str);

impl fmt::Display for ElfError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "not a readable ELF32 little-endian file: {}", self.0)
    }
}

impl std::error::Error for ElfError {}

const SHF_WRITE: u32 = 1;
const SHF_ALLOC: u32 = 2;
const SHT_NOBITS: u32 = 8;

fn u16_at(b: &[u8], o: usize) -> Result<u16, ElfError> {
    b.get(o..o + 2)
        .map(|s| u16::from_le_bytes([s[0], s[1]]))
        .ok_or(ElfError("truncated"))
}

fn u32_at(b: &[u8], o: usize) -> Result<u32, ElfError> {
    b.get(o..o + 4)
        .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]))
        .ok_or(ElfError("truncated"))
}

/// Sums the allocated sections of `elf`: read-only ones to flash, writable ones with
/// contents to `.data`, writable ones without (`NOBITS`) to `.bss`.
pub fn sections(elf: &[u8]) -> Result<Sections, ElfError> {
    if elf.get(..4) != Some(b"\x7fELF") {
        return Err(ElfError("bad magic"));
    }
    if elf.get(4) != Some(&1) || elf.get(5) != Some(&1) {
        return Err(ElfError("not 32-bit little-endian"));
    }
    let shoff = u32_at(elf, 0x20)? as usize;
    let shentsize = u16_at(elf, 0x2e)? as usize;
    let shnum = u16_at(elf, 0x30)? as usize;
    if shentsize < 40 {
        return Err(ElfError("bad section header size"));
    }
    let mut s = Sections::default();
    for i in 0..shnum {
        let h = shoff + i * shentsize;
        let kind = u32_at(elf, h + 4)?;
        let flags = u32_at(elf, h + 8)?;
        let size = u64::from(u32_at(elf, h + 20)?);
        if flags & SHF_ALLOC == 0 {
            continue;
        }
        if flags & SHF_WRITE == 0 {
            s.flash_ro += size;
        } else if kind == SHT_NOBITS {
            s.bss += size;
        } else {
            s.data += size;
        }
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-made ELF32 with a null section, .text (AX, 100), .data (WA, 8), .bss (WA, NOBITS
    /// 40) and .debug (not allocated, 1000).
    fn tiny_elf() -> Vec<u8> {
        let mut b = vec![0u8; 52];
        b[..4].copy_from_slice(b"\x7fELF");
        b[4] = 1;
        b[5] = 1;
        let shoff = 52u32;
        b[0x20..0x24].copy_from_slice(&shoff.to_le_bytes());
        b[0x2e..0x30].copy_from_slice(&40u16.to_le_bytes());
        b[0x30..0x32].copy_from_slice(&5u16.to_le_bytes());
        let sec = |kind: u32, flags: u32, size: u32| {
            let mut h = vec![0u8; 40];
            h[4..8].copy_from_slice(&kind.to_le_bytes());
            h[8..12].copy_from_slice(&flags.to_le_bytes());
            h[20..24].copy_from_slice(&size.to_le_bytes());
            h
        };
        b.extend(sec(0, 0, 0));
        b.extend(sec(1, SHF_ALLOC | 4, 100));
        b.extend(sec(1, SHF_ALLOC | SHF_WRITE, 8));
        b.extend(sec(SHT_NOBITS, SHF_ALLOC | SHF_WRITE, 40));
        b.extend(sec(1, 0, 1000));
        b
    }

    #[test]
    fn sums_sections() {
        let s = sections(&tiny_elf()).unwrap();
        assert_eq!((s.flash_ro, s.data, s.bss), (100, 8, 40));
        assert_eq!((s.flash(), s.ram()), (108, 48));
    }

    #[test]
    fn rejects_garbage() {
        assert!(sections(b"hello").is_err());
        let mut e = tiny_elf();
        e.truncate(60);
        assert!(sections(&e).is_err());
    }
}
