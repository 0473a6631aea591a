//! [`ParamSet`]: enumerate the parameter tensors of an owned parameter struct.

/// A fixed set of flat `f32` parameter tensors (weights, biases, …).
///
/// Optimisers and (de)serialisers walk `0..TENSORS` instead of knowing each struct's fields.
/// Gradient accumulators have the same type as the parameters, so tensor `i` of the gradient
/// lines up with tensor `i` of the parameters.
pub trait ParamSet {
    /// Number of tensors.
    const TENSORS: usize;

    /// Tensor `i`, flattened in row-major order of the field; empty when `i >= TENSORS`.
    fn tensor(&self, i: usize) -> &[f32];

    /// Tensor `i`, mutably; empty when `i >= TENSORS`.
    fn tensor_mut(&mut self, i: usize) -> &mut [f32];

    /// Whether tensor `i` is trained (false for buffers such as BatchNorm running statistics,
    /// which optimisers must leave alone, weight decay included).
    fn trainable(&self, i: usize) -> bool {
        i < Self::TENSORS
    }

    /// Sets every value to zero (e.g. to reset a gradient accumulator).
    fn zero(&mut self) {
        for i in 0..Self::TENSORS {
            self.tensor_mut(i).fill(0.0);
        }
    }

    /// Total number of scalars over all tensors.
    fn num_params(&self) -> usize {
        (0..Self::TENSORS).map(|i| self.tensor(i).len()).sum()
    }

    /// Multiplies every value by `a` (e.g. to average accumulated gradients).
    fn scale(&mut self, a: f32) {
        for i in 0..Self::TENSORS {
            for v in self.tensor_mut(i) {
                *v *= a;
            }
        }
    }

    /// `self += a · other`, tensor by tensor.
    fn add_scaled(&mut self, a: f32, other: &Self) {
        for i in 0..Self::TENSORS {
            for (v, &o) in self.tensor_mut(i).iter_mut().zip(other.tensor(i)) {
                *v += a * o;
            }
        }
    }

    /// True when no value is NaN or infinite.
    fn all_finite(&self) -> bool {
        (0..Self::TENSORS).all(|i| self.tensor(i).iter().all(|v| v.is_finite()))
    }
}

/// Implements [`ParamSet`] for a struct whose fields are themselves parameter sets, numbering
/// the tensors field by field in the order given.
macro_rules! impl_param_set_composite {
    (impl[$($gen:tt)*] $ty:ty { $($f:ident : $ft:ty),+ $(,)? }) => {
        impl<$($gen)*> $crate::nn::ParamSet for $ty {
            const TENSORS: usize = 0 $(+ <$ft as $crate::nn::ParamSet>::TENSORS)+;

            #[allow(unused_assignments)]
            fn tensor(&self, i: usize) -> &[f32] {
                let mut base = 0;
                $(
                    let n = <$ft as $crate::nn::ParamSet>::TENSORS;
                    if i < base + n {
                        return $crate::nn::ParamSet::tensor(&self.$f, i - base);
                    }
                    base += n;
                )+
                &[]
            }

            #[allow(unused_assignments)]
            fn tensor_mut(&mut self, i: usize) -> &mut [f32] {
                let mut base = 0;
                $(
                    let n = <$ft as $crate::nn::ParamSet>::TENSORS;
                    if i < base + n {
                        return $crate::nn::ParamSet::tensor_mut(&mut self.$f, i - base);
                    }
                    base += n;
                )+
                &mut []
            }

            #[allow(unused_assignments)]
            fn trainable(&self, i: usize) -> bool {
                let mut base = 0;
                $(
                    let n = <$ft as $crate::nn::ParamSet>::TENSORS;
                    if i < base + n {
                        return $crate::nn::ParamSet::trainable(&self.$f, i - base);
                    }
                    base += n;
                )+
                false
            }
        }
    };
}
pub(crate) use impl_param_set_composite;
