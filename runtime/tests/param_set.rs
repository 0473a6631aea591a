//! `ParamSet` enumerates every scalar of every parameter struct exactly once.

use tfstl::encoder::{CnnParams, InitStateParams, MlpEncoderParams};
use tfstl::nn::{ConcatDenseParams, DenseParams, LstmParams, ParamSet};

/// Writes a distinct value into every scalar through `tensor_mut`, then checks that the
/// tensors tile the struct (as many scalars as `size_of`), that values read back, and that
/// out-of-range indices are empty.
fn check<P: ParamSet>(p: &mut P) {
    let mut k = 0.0f32;
    for i in 0..P::TENSORS {
        for v in p.tensor_mut(i) {
            k += 1.0;
            *v = k;
        }
    }
    assert_eq!(p.num_params() * 4, core::mem::size_of::<P>());
    assert_eq!(k as usize, p.num_params());
    let mut want = 0.0f32;
    for i in 0..P::TENSORS {
        for &v in p.tensor(i) {
            want += 1.0;
            assert_eq!(v, want);
        }
    }
    assert!(p.tensor(P::TENSORS).is_empty());
    assert!(p.tensor_mut(P::TENSORS + 3).is_empty());
    assert!(!p.trainable(P::TENSORS));
    assert!(p.all_finite());
    p.tensor_mut(P::TENSORS - 1)[0] = f32::NAN;
    assert!(!p.all_finite());
    p.zero();
    assert!((0..P::TENSORS).all(|i| p.tensor(i).iter().all(|&v| v == 0.0)));
}

#[test]
fn every_params_struct_is_covered() {
    check(&mut DenseParams::<5, 3>::zeros());
    check(&mut ConcatDenseParams::<4, 2, 3>::zeros());
    check(&mut *Box::new(LstmParams::<4, 16>::zeros()));
    check(&mut CnnParams::<2, 3, 4>::zeros());
    check(&mut MlpEncoderParams::<3, 5>::zeros());
    check(&mut *Box::new(InitStateParams::<6, 4, 8>::zeros()));
    assert_eq!(InitStateParams::<6, 4, 8>::TENSORS, 14);
}

#[test]
fn batchnorm_running_stats_are_not_trainable() {
    let p = CnnParams::<4, 4, 8>::zeros();
    let trainable: Vec<bool> = (0..8).map(|i| p.trainable(i)).collect();
    assert_eq!(
        trainable,
        [true, true, true, true, false, false, true, true]
    );
    assert_eq!(p.tensor(4).as_ptr(), p.bn_mean.as_ptr());
    assert_eq!(p.tensor(5).as_ptr(), p.bn_var.as_ptr());
}

#[test]
fn scale_and_add_scaled() {
    let mut a = DenseParams::<2, 2>::zeros();
    a.w = [[1.0, 2.0], [3.0, 4.0]];
    a.b = [5.0, 6.0];
    let b = a.clone();
    a.scale(0.5);
    a.add_scaled(2.0, &b);
    assert_eq!(a.w, [[2.5, 5.0], [7.5, 10.0]]);
    assert_eq!(a.b, [12.5, 15.0]);
}
