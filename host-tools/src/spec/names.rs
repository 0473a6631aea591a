//! Signal names ↔ signal indices (the columns of the signal matrix).

/// Resolves the signal names a spec uses to indices.
///
/// Two policies: [`SignalNames::fixed`] — the names are given (e.g. CSV columns) and a name
/// outside them is an error; [`SignalNames::in_order`] — every new name gets the next index, in
/// order of first appearance (for checking a spec on its own).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SignalNames {
    names: Vec<String>,
    fixed: bool,
}

/// A name [`SignalNames::resolve`] could not resolve.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ResolveError {
    /// The list is fixed and does not hold the name.
    Unknown,
    /// More names than a `u16` index can hold.
    TooMany,
}

impl SignalNames {
    /// A fixed list: name `i` is signal `i`. With duplicates, the first wins.
    pub fn fixed<S: Into<String>>(names: impl IntoIterator<Item = S>) -> Self {
        SignalNames {
            names: names.into_iter().map(Into::into).collect(),
            fixed: true,
        }
    }

    /// An empty list that assigns indices in order of first appearance.
    pub fn in_order() -> Self {
        SignalNames {
            names: Vec::new(),
            fixed: false,
        }
    }

    /// The index of `name`, assigning the next one if the list is not fixed.
    pub fn resolve(&mut self, name: &str) -> Result<u16, ResolveError> {
        if let Some(i) = self.index_of(name) {
            return Ok(i);
        }
        if self.fixed {
            return Err(ResolveError::Unknown);
        }
        let i = u16::try_from(self.names.len()).map_err(|_| ResolveError::TooMany)?;
        self.names.push(name.to_owned());
        Ok(i)
    }

    /// The index of `name`, if known.
    pub fn index_of(&self, name: &str) -> Option<u16> {
        self.names
            .iter()
            .position(|n| n == name)
            .and_then(|i| u16::try_from(i).ok())
    }

    /// The name of signal `i`.
    pub fn name(&self, i: u16) -> Option<&str> {
        self.names.get(i as usize).map(String::as_str)
    }

    /// All names, by index.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Whether the list is fixed.
    pub fn is_fixed(&self) -> bool {
        self.fixed
    }
}
