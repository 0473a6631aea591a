//! Firmware footprint snapshots: `key value` lines committed next to the firmware
//! (`firmware/footprint-h32.txt`, `firmware/footprint-stm32f4-h32.txt`), compared on every CI
//! run so a regression shows up as a diff.

use serde::Serialize;
use std::fmt::Write as _;

/// What a firmware variant occupies.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Footprint {
    /// Flash: `.vector_table + .text + .rodata + .data`.
    pub flash_bytes: u64,
    /// Static RAM: `.data + .bss`.
    pub ram_static_bytes: u64,
    /// Peak stack measured by painting.
    pub stack_peak_bytes: u64,
}

impl Footprint {
    /// Static RAM plus peak stack.
    pub fn ram_total(&self) -> u64 {
        self.ram_static_bytes + self.stack_peak_bytes
    }

    fn fields(&self) -> [(&'static str, u64); 3] {
        [
            ("flash_bytes", self.flash_bytes),
            ("ram_static_bytes", self.ram_static_bytes),
            ("stack_peak_bytes", self.stack_peak_bytes),
        ]
    }

    /// Compares with `snapshot`: lines `key snapshot → now (±%)` for every field, and whether
    /// any field grew by more than `tolerance` (a fraction, e.g. 0.02).
    pub fn compare(&self, snapshot: &Footprint, tolerance: f64) -> (Vec<String>, bool) {
        let mut lines = Vec::new();
        let mut regressed = false;
        for ((k, now), (_, was)) in self.fields().into_iter().zip(snapshot.fields()) {
            let pct = if was == 0 {
                if now == 0 { 0.0 } else { f64::INFINITY }
            } else {
                (now as f64 - was as f64) / was as f64 * 100.0
            };
            let bad = now as f64 > was as f64 * (1.0 + tolerance);
            regressed |= bad;
            let mark = if bad {
                "  REGRESSION"
            } else if (now as f64) < was as f64 * (1.0 - tolerance) {
                "  (smaller: update the snapshot)"
            } else {
                ""
            };
            lines.push(format!("{k}: {was} -> {now} ({pct:+.1}%){mark}"));
        }
        (lines, regressed)
    }
}

/// A committed snapshot: which variant on which board, and its footprint.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Snapshot {
    /// `h32`, `h128`.
    pub variant: String,
    /// `mps2-an386` (also what a snapshot without a `board` line is), `stm32f4`, …
    pub board: String,
    /// What it occupies.
    pub footprint: Footprint,
}

impl Snapshot {
    /// The board of a snapshot that names none.
    pub const DEFAULT_BOARD: &'static str = "mps2-an386";

    /// The snapshot's text.
    pub fn to_text(&self) -> String {
        let mut s = String::from(
            "# tfstl firmware footprint; regenerate with\n\
             # tfstl verify-latency --qemu --board BOARD --weights W --write-snapshot FILE\n",
        );
        let _ = writeln!(s, "variant {}", self.variant);
        let _ = writeln!(s, "board {}", self.board);
        for (k, v) in self.footprint.fields() {
            let _ = writeln!(s, "{k} {v}");
        }
        s
    }

    /// Parses a snapshot.
    pub fn parse(text: &str) -> Result<Snapshot, String> {
        let mut variant = None;
        let mut board = None;
        let mut f = Footprint::default();
        let mut seen = 0;
        for (no, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() || line.starts_with('#') {
                continue;
            }
            let (k, v) = line
                .split_once(' ')
                .ok_or_else(|| format!("line {}: expected `key value`", no + 1))?;
            let v = v.trim();
            let num = || {
                v.parse::<u64>()
                    .map_err(|_| format!("line {}: `{v}` is not a byte count", no + 1))
            };
            match k {
                "variant" => variant = Some(v.to_owned()),
                "board" => board = Some(v.to_owned()),
                "flash_bytes" => (f.flash_bytes, seen) = (num()?, seen | 1),
                "ram_static_bytes" => (f.ram_static_bytes, seen) = (num()?, seen | 2),
                "stack_peak_bytes" => (f.stack_peak_bytes, seen) = (num()?, seen | 4),
                _ => return Err(format!("line {}: unknown key `{k}`", no + 1)),
            }
        }
        match (variant, seen) {
            (Some(variant), 7) => Ok(Snapshot {
                variant,
                board: board.unwrap_or_else(|| Self::DEFAULT_BOARD.to_owned()),
                footprint: f,
            }),
            _ => Err(
                "snapshot lacks variant, flash_bytes, ram_static_bytes or stack_peak_bytes".into(),
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_compare() {
        let f = Footprint {
            flash_bytes: 1000,
            ram_static_bytes: 500,
            stack_peak_bytes: 100,
        };
        let snap = Snapshot {
            variant: "h32".into(),
            board: "stm32f4".into(),
            footprint: f,
        };
        assert_eq!(Snapshot::parse(&snap.to_text()).unwrap(), snap);
        // The committed mps2-an386 snapshots name no board.
        let old = "variant h32\nflash_bytes 1\nram_static_bytes 2\nstack_peak_bytes 3\n";
        assert_eq!(Snapshot::parse(old).unwrap().board, "mps2-an386");
        let bigger = Footprint {
            flash_bytes: 1030,
            ..f
        };
        assert!(!bigger.compare(&f, 0.05).1);
        assert!(bigger.compare(&f, 0.02).1);
        let (lines, bad) = f.compare(&bigger, 0.02);
        assert!(!bad && lines[0].contains("smaller"));
        assert!(Snapshot::parse("variant h32\nflash_bytes 1\n").is_err());
        assert!(Snapshot::parse("variant h32\nflash_bytes x\n").is_err());
        assert!(Snapshot::parse("variant h32\nchip f4\n").is_err());
    }
}
