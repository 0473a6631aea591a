//! Offline synthesis (Algorithm 1 of the paper) on the host.

pub mod objective;
