//! Host tools for tfstl: the library behind the `tfstl` binary.
//!
//! Every command's logic lives in a module here; `main.rs` only parses arguments, calls into the
//! library and turns errors into one line on stderr with exit status 2.
