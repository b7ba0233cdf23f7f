use super::storage::*;
use super::*;
use crate::columns::{Columns, ColumnsMut};
use crate::cost::powers::CODE_TABLE;
use crate::cost::{Cost, Gradient, SeparableCost};
use std::sync::Arc;

fn t(agent: usize, resource: usize, coef: f64, power: f64) -> Term {
    Term {
        agent,
        resource,
        coef,
        power,
    }
}

/// A field's products factor only where every value and type gives the table's bits.
#[test]
fn a_field_factors_only_where_every_entry_is_the_product() {
    let mut table = [0.0; CODE_TABLE];
    for v in 0..32usize {
        for (t, m) in [1.5, 0.25, 0.0, 3.0].into_iter().enumerate() {
            table[v << 2 | t] = m * v as f64;
        }
    }
    let field = |table: [f64; CODE_TABLE], low| CodeField {
        shift: 5,
        mask: 0x1f << 2,
        low,
        table: Arc::new(table),
    };
    let f = field(table, 3).factor(4.0).unwrap();
    assert_eq!((f.pos, f.mask, f.mult), (7, 0x1f, [6.0, 1.0, 0.0, 12.0]));
    assert_eq!(f.scaled, [6.0 / 128.0, 1.0 / 128.0, 0.0, 12.0 / 128.0]);
    for code in [0u32, 1, 2 | 17 << 7, 3 | 31 << 7 | 0xabc << 12] {
        let v = f64::from((code >> 7) & 31);
        assert_eq!(
            f.at(code),
            4.0 * table[(code as usize >> 5 & 0x7c) | (code & 3) as usize]
        );
        assert_eq!(f.at(code), f.mult[(code & 3) as usize] * v);
    }
    // One entry off by an ulp, or no type bits: no factor.
    let mut off = table;
    off[29 << 2 | 1] = f64::from_bits(off[29 << 2 | 1].to_bits() + 1);
    assert!(field(off, 3).factor(4.0).is_none());
    assert!(field(table, 0).factor(4.0).is_none());
    // A field reaching bit 31 cannot be permuted by the type in its 64-bit lane.
    let high = CodeField {
        shift: 25,
        ..field(table, 3)
    };
    assert!(high.factor(4.0).is_none());
}

#[test]
fn merges_equal_powers_and_evaluates() {
    let f = SeparablePolynomial::from_terms(
        2,
        2,
        &[
            t(0, 0, 1.0, 2.0),
            t(0, 0, 2.0, 2.0),
            t(0, 1, 1.0, 2.5),
            t(1, 0, 4.0, 4.0),
            t(1, 1, 1.0, 1.0),
            t(1, 1, 1.0, 3.0),
        ],
    )
    .unwrap();
    assert_eq!(f.powers(0), vec![2.0, 4.0]);
    assert_eq!(f.coefficients(0, 2.0).unwrap().to_vec(), [3.0, 0.0]);
    let x = [2.0, 0.5, 4.0, 2.0]; // agent 0: (2, 4); agent 1: (0.5, 2)
    let mut c = [0.0; 2];
    f.cost_block(0..2, Columns::new(&x, 2), &mut c).unwrap();
    assert!((c[0] - (3.0 * 4.0 + 4f64.powf(2.5))).abs() < 1e-12);
    assert!((c[1] - (4.0 * 0.0625 + 2.0 + 8.0)).abs() < 1e-12);
    let mut g = [0.0; 4];
    f.gradient_block(0..2, Columns::new(&x, 2), ColumnsMut::new(&mut g, 2))
        .unwrap();
    assert_eq!(g[0], 12.0);
    assert!((g[1] - 16.0 * 0.125).abs() < 1e-15);
    assert!((g[2] - 2.5 * 4f64.powf(1.5)).abs() < 1e-12);
    assert_eq!(g[3], 1.0 + 12.0);
    assert_eq!(f.piece_derivative(1, 1, 2.0), 13.0);
    assert_eq!(f.piece_second_derivative(1, 1, 2.0), 12.0);
    assert_eq!(f.piece_ratio_at_zero(0, 0), Some(6.0));
    assert_eq!(f.piece_ratio_at_zero(1, 0), Some(0.0));
    assert_eq!(f.piece_ratio_at_zero(0, 1), Some(0.0)); // 2.5 x^1.5 / x -> 0
    assert_eq!(f.piece_ratio_at_zero(1, 1), None); // the linear term: 1 / x -> inf
}

#[test]
fn ratio_is_the_derivative_over_x_without_division() {
    let f = SeparablePolynomial::from_terms(
        2,
        2,
        &[
            t(0, 0, 3.0, 2.0),
            t(0, 0, 1.5, 6.0),
            t(1, 0, 4.0, 4.0),
            t(0, 1, 1.0, 2.5),
            t(1, 1, 1.0, 3.0),
        ],
    )
    .unwrap();
    assert!(f.ratio_is_polynomial(0) && !f.ratio_is_polynomial(1));
    for &x in &[0.3, 1.0, 2.7] {
        for i in 0..2 {
            let r = f.piece_ratio(i, 0, x).unwrap();
            let want = f.piece_derivative(i, 0, x) / x;
            assert!(
                (r - want).abs() <= 1e-14 * want.abs(),
                "agent {i}, x {x}: {r} vs {want}"
            );
        }
    }
    assert_eq!(f.piece_ratio(0, 0, 0.0), f.piece_ratio_at_zero(0, 0));
    assert_eq!(f.piece_ratio(1, 0, 0.0), Some(0.0));
    assert_eq!(f.piece_ratio(0, 1, 1.0), None);
    let x = [0.0, 1.7];
    let mut out = [9.0; 2];
    assert!(f.ratio_column(0, 0..2, &x, &mut out));
    assert_eq!(
        out,
        [f.piece_ratio(0, 0, 0.0).unwrap(), f.piece_ratio(1, 0, 1.7).unwrap()]
    );
    assert!(!f.ratio_column(1, 0..2, &x, &mut out));
}

#[test]
fn slots_build_the_same_family_as_terms() {
    let terms = [
        t(0, 0, 3.0, 2.0),
        t(1, 0, 4.0, 4.0),
        t(0, 1, 1.0, 2.5),
        t(1, 1, 1.0, 3.0),
        t(1, 1, 2.0, 3.0),
    ];
    let a = SeparablePolynomial::from_terms(2, 2, &terms).unwrap();
    let b = SeparablePolynomial::from_slots(
        2,
        vec![
            vec![(4.0, vec![0.0, 4.0]), (2.0, vec![3.0, 0.0])],
            vec![(3.0, vec![0.0, 1.0]), (2.5, vec![1.0, 0.0]), (3.0, vec![0.0, 2.0])],
        ],
    )
    .unwrap();
    assert_eq!(a.terms(), b.terms());
    for j in 0..2 {
        assert_eq!(a.powers(j), b.powers(j));
    }
    let e = SeparablePolynomial::from_slots(2, vec![vec![(2.0, vec![1.0])]]).unwrap_err();
    assert!(e.to_string().contains("slots[0][0].coefficients = 1 values"), "{e}");
    let e = SeparablePolynomial::from_slots(1, vec![vec![(2.0, vec![-1.0])]]).unwrap_err();
    assert!(e.to_string().contains("slots[0][0].coefficients[0] = -1"), "{e}");
    let e = SeparablePolynomial::from_slots(1, vec![vec![(0.5, vec![1.0])]]).unwrap_err();
    assert!(e.to_string().contains("slots[0][0].power = 0.5"), "{e}");
    let e = SeparablePolynomial::from_slots(1, vec![vec![(1.0, vec![1.0])]]).unwrap_err();
    assert!(e.to_string().contains("not strictly convex"), "{e}");
}

#[test]
fn rejects_bad_terms() {
    let e = SeparablePolynomial::from_terms(1, 1, &[t(0, 0, -1.0, 2.0)]).unwrap_err();
    assert!(e.to_string().contains("terms[0].coef = -1"), "{e}");
    let e = SeparablePolynomial::from_terms(1, 1, &[t(0, 0, 1.0, 0.5)]).unwrap_err();
    assert!(e.to_string().contains("terms[0].power = 0.5"), "{e}");
    let e = SeparablePolynomial::from_terms(1, 1, &[t(0, 0, f64::NAN, 2.0)]).unwrap_err();
    assert!(e.to_string().contains("coef = NaN"), "{e}");
    let e = SeparablePolynomial::from_terms(1, 1, &[t(3, 0, 1.0, 2.0)]).unwrap_err();
    assert!(e.to_string().contains("terms[0].agent = 3"), "{e}");
    let e = SeparablePolynomial::from_terms(2, 1, &[t(0, 0, 1.0, 2.0)]).unwrap_err();
    assert!(e.to_string().contains("agent 1, resource 0 has no terms"), "{e}");
    let e = SeparablePolynomial::from_terms(1, 1, &[t(0, 0, 0.0, 2.0), t(0, 0, 1.0, 1.0)]).unwrap_err();
    assert!(e.to_string().contains("not strictly convex"), "{e}");
}
