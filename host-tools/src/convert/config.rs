//! Where a converted model's configuration comes from: standardisation statistics (tensors or
//! `--stats FILE`), provenance and today's date.

use crate::tfw::{OwnedProvenance, WeightsError};
use std::path::Path;

/// `--stats FILE`: `{"mean": [6 numbers], "std": [6 numbers]}` over `[x, y, ψ, V, a, δ]`.
#[derive(Clone, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StatsFile {
    /// Means.
    pub mean: [f32; 6],
    /// Standard deviations (> 0).
    pub std: [f32; 6],
}

/// Reads a `--stats` file.
pub fn read_stats(path: &Path) -> Result<([f32; 6], [f32; 6]), WeightsError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| WeightsError::at(&shown, format!("cannot read: {e}")))?;
    let s: StatsFile = serde_json::from_str(&text).map_err(|e| {
        WeightsError::at(
            &shown,
            format!("not a stats file ({{\"mean\": [6 numbers], \"std\": [6 numbers]}}): {e}"),
        )
    })?;
    Ok((s.mean, s.std))
}

/// The civil date `(year, month, day)` of a day count since 1970-01-01 (proleptic Gregorian).
pub fn civil_from_days(days: i64) -> (i64, u32, u32) {
    // Shift the epoch to 0000-03-01 so leap days fall at the end of a 400-year era.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097); // day of era, 0..146097
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365; // year of era
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100); // day of (March-based) year
    let mp = (5 * doy + 2) / 153; // March-based month
    let day = (doy - (153 * mp + 2) / 5 + 1) as u32;
    let month = if mp < 10 { mp + 3 } else { mp - 9 } as u32;
    let year = yoe + era * 400 + i64::from(month <= 2);
    (year, month, day)
}

/// Today's date as `YYYY-MM-DD` (UTC), or that of `SOURCE_DATE_EPOCH` when it is set, so
/// builds can be reproduced.
pub fn today() -> String {
    let secs = std::env::var("SOURCE_DATE_EPOCH")
        .ok()
        .and_then(|s| s.trim().parse::<i64>().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs() as i64)
        });
    let (y, m, d) = civil_from_days(secs.div_euclid(86_400));
    format!("{y:04}-{m:02}-{d:02}")
}

/// Provenance of a fresh conversion of `source`.
pub fn fresh_provenance(source: &str, note: String) -> OwnedProvenance {
    OwnedProvenance {
        producer: format!("tfstl-tools {} convert", env!("CARGO_PKG_VERSION")),
        source: source.to_owned(),
        seed: 0,
        created: today(),
        note,
    }
}

#[cfg(test)]
mod tests {
    use super::civil_from_days;

    #[test]
    fn civil_dates() {
        assert_eq!(civil_from_days(0), (1970, 1, 1));
        assert_eq!(civil_from_days(59), (1970, 3, 1));
        assert_eq!(civil_from_days(11_016), (2000, 2, 29));
        assert_eq!(civil_from_days(-1), (1969, 12, 31));
        // 2026-01-01: 56 years, 14 leap days.
        assert_eq!(civil_from_days(56 * 365 + 14), (2026, 1, 1));
    }
}
