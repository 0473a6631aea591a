//! The typed side of `inspect`: does the blob decode with the runtime's types in this build.

use crate::registry::{HostModel, HostView, ModelVisitor, with_model};
use crate::tfw::TfwFile;

struct Describe;

impl ModelVisitor for Describe {
    type Output = String;

    fn visit<V: HostView<NE>, const NE: usize, const NH: usize>(
        self,
        _: &HostModel<'_, V, NH, NE>,
    ) -> String {
        format!("ok as Model<{}, NH = {NH}>", V::describe())
    }
}

/// `ok as Model<…>`, or the decode error / unsupported-shape message.
pub fn probe(f: &TfwFile) -> String {
    with_model(f, Describe).unwrap_or_else(|e| e.0)
}
