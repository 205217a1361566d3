//! Integration tests of the linear algebra (matrix exponential, ZOH, DARE, LQR gain) against
//! closed forms and the Riccati equation itself.

use nalgebra::{Matrix1, Matrix2, Matrix3, Matrix4, SMatrix, Vector1, Vector4};
use pendubot_core::linalg::{dare, expm, lqr_gain};
use pendubot_core::model::linearize::{linearize, zoh, Linear};
use pendubot_core::model::Params;

fn max_abs<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> f64 {
    m.iter().fold(0.0f64, |a, v| a.max(v.abs()))
}

// ---------------------------------------------------------------------------------------------
// 6. expm and ZOH
// ---------------------------------------------------------------------------------------------

#[test]
fn expm_of_rotation_generator_is_a_rotation() {
    for (w, t) in [(1.0, 0.3), (2.0, 1.5), (5.0, 4.0), (100.0, 0.0005)] {
        let m = Matrix2::new(0.0, -w, w, 0.0) * t;
        let e = expm(&m);
        let (s, c) = (w * t as f64).sin_cos();
        let want = Matrix2::new(c, -s, s, c);
        let err = max_abs(&(e - want));
        assert!(err < 1e-12, "w t = {}: error {err:e}\n{e}", w * t);
    }
}

#[test]
fn expm_of_nilpotent_matrix_is_a_finite_series() {
    // N³ = 0: exp(N) = I + N + N²/2.
    let n = Matrix3::new(0.0, 1.0, 2.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0);
    let want = Matrix3::new(1.0, 1.0, 3.5, 0.0, 1.0, 3.0, 0.0, 0.0, 1.0);
    let err = max_abs(&(expm(&n) - want));
    assert!(err < 1e-13, "error {err:e}");
    // Scaled by 10 (forces scaling and squaring): I + 10N + 50N².
    let want = Matrix3::new(1.0, 10.0, 170.0, 0.0, 1.0, 30.0, 0.0, 0.0, 1.0);
    let e = expm(&(n * 10.0));
    let err = max_abs(&(e - want));
    assert!(err < 1e-10, "error {err:e}\n{e}");
}

#[test]
fn expm_of_diagonal_and_zero_matrices() {
    let z = Matrix3::<f64>::zeros();
    assert_eq!(expm(&z), Matrix3::identity());
    let d = Matrix2::new(1.0, 0.0, 0.0, -2.0);
    let e = expm(&d);
    assert!((e[(0, 0)] - 1f64.exp()).abs() < 1e-14);
    assert!((e[(1, 1)] - (-2f64).exp()).abs() < 1e-14);
    assert!(e[(0, 1)].abs() < 1e-15 && e[(1, 0)].abs() < 1e-15);
    // exp(A) exp(−A) = I for a general 4×4 (the A_u linearization times 0.1 s).
    let a = linearize(&Params::p1(), 0.0, 0.0).unwrap().a * 0.1;
    let prod = expm(&a) * expm(&(-a));
    let err = max_abs(&(prod - Matrix4::identity()));
    assert!(err < 1e-10, "exp(A)exp(-A) - I = {err:e}");
}

#[test]
fn zoh_of_double_integrator_and_oscillator() {
    // Block 1: double integrator x1' = x2, x2' = u. Block 2: oscillator x3' = x4,
    // x4' = −ω² x3 + u.
    let w = 3.0;
    let mut a = Matrix4::zeros();
    a[(0, 1)] = 1.0;
    a[(2, 3)] = 1.0;
    a[(3, 2)] = -w * w;
    let lin = Linear {
        a,
        b: Vector4::new(0.0, 1.0, 0.0, 1.0),
        x_eq: [0.0; 4],
        u_eq: 0.0,
    };
    for t in [0.0005, 0.01, 0.1, 0.7] {
        let d = zoh(&lin, t);
        let (s, c) = (w * t).sin_cos();
        #[rustfmt::skip]
        let ad = Matrix4::new(
            1.0, t,   0.0,        0.0,
            0.0, 1.0, 0.0,        0.0,
            0.0, 0.0, c,          s / w,
            0.0, 0.0, -w * s,     c,
        );
        let bd = Vector4::new(t * t / 2.0, t, (1.0 - c) / (w * w), s / w);
        let ea = max_abs(&(d.a - ad));
        let eb = max_abs(&(d.b - bd));
        assert!(ea < 1e-13, "T = {t}: Ad error {ea:e}\n{}", d.a);
        assert!(eb < 1e-13, "T = {t}: Bd error {eb:e}\n{}", d.b);
        assert_eq!(d.x_eq, lin.x_eq);
        assert_eq!(d.u_eq, lin.u_eq);
    }
}

// ---------------------------------------------------------------------------------------------
// 7. DARE
// ---------------------------------------------------------------------------------------------

#[test]
fn dare_scalar_closed_form() {
    // P = a²P − a²b²P²/(r + b²P) + q  ⇔  b²P² + (r − a²r − qb²)P − qr = 0.
    for (a, b, q, r) in [
        (1.2, 0.5, 2.0, 1.0),
        (0.9, 2.0, 1.0, 0.1),
        (1.0, 1.0, 1.0, 1.0),
    ] {
        let p = dare(&Matrix1::new(a), &Vector1::new(b), &Matrix1::new(q), r).unwrap()[(0, 0)];
        let bb = r - a * a * r - q * b * b;
        let want = (-bb + (bb * bb + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b);
        assert!(
            (p - want).abs() < 1e-12 * want,
            "a={a} b={b}: P = {p}, expected {want}"
        );
        let k = lqr_gain(&Matrix1::new(a), &Vector1::new(b), &Matrix1::new(p), r)[(0, 0)];
        let k_want = b * want * a / (r + b * b * want);
        assert!((k - k_want).abs() < 1e-12 * k_want.abs());
        assert!((a - b * k).abs() < 1.0, "closed loop unstable");
    }
}

#[test]
fn dare_residual_for_the_upright_model() {
    let d = zoh(&linearize(&Params::p1(), 0.0, 0.0).unwrap(), 0.0005);
    let q = Matrix4::from_diagonal(&Vector4::new(13.0, 5.0, 5.0, 3.0));
    let r = 1.0;
    let p = dare(&d.a, &d.b, &q, r).expect("DARE converges");
    let (a, b) = (d.a, d.b);
    let pb = p * b;
    let s = r + (b.transpose() * pb)[(0, 0)];
    let rhs = a.transpose() * p * a - a.transpose() * pb * pb.transpose() * a / s + q;
    let residual = (p - rhs).norm() / p.norm();
    assert!(residual < 1e-9, "relative Riccati residual {residual:e}");
    // Symmetric positive definite.
    let asym = (p - p.transpose()).norm() / p.norm();
    assert!(asym < 1e-12, "asymmetry {asym:e}");
    let eig = p.symmetric_eigen().eigenvalues;
    for e in eig.iter() {
        assert!(*e > 0.0, "P not positive definite: eigenvalues {eig}");
    }
    assert!(p.cholesky().is_some());
    // The gain stabilizes the discrete closed loop.
    let k = lqr_gain(&a, &b, &p, r);
    let acl = a - b * k;
    for e in acl.complex_eigenvalues().iter() {
        assert!(
            e.norm() < 1.0,
            "closed-loop eigenvalue {e} outside the unit circle"
        );
    }
}
