//! Signal Temporal Logic: formulas, signal maps, robustness and its gradient.
