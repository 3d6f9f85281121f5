use std::f64::consts::{E, PI};

use num_dual::{Dual, Dual64};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::program::{Arith, Func1, Op};
use super::*;

type Dual2 = Dual<Dual64>;

fn xy() -> Scope<'static> {
    Scope::with_states(&["x", "y"]).time("t")
}

fn ev(text: &str, x: &[f64]) -> f64 {
    Expr::compile(text, &xy(), "test")
        .unwrap_or_else(|e| panic!("{e}"))
        .eval(x, 0.0)
}

fn err(text: &str, scope: &Scope<'_>) -> ExprError {
    match Expr::compile(text, scope, "f[2]") {
        Ok(e) => panic!("`{text}` compiled to {:?}", e.ops),
        Err(e) => e,
    }
}

/// The message names the field, the column and the text, and contains `what`.
fn assert_message(e: &ExprError, text: &str, column: usize, what: &str) {
    let m = e.to_string();
    assert!(
        m.starts_with(&format!("f[2]: column {column} of `{text}`: ")),
        "{m}"
    );
    assert!(m.contains(what), "`{what}` not in: {m}");
    assert!(!m.contains('\n'), "{m}");
    assert_eq!(e.location().column, column);
    assert_eq!(e.location().field, "f[2]");
    assert_eq!(e.location().text, text);
}

#[test]
fn arithmetic_and_precedence_match_closed_forms() {
    let x = [3.0, -2.0];
    assert_eq!(ev("-x^2", &x), -9.0);
    assert_eq!(ev("-x**2", &x), -9.0);
    assert_eq!(ev("(-x)^2", &x), 9.0);
    assert_eq!(ev("2^3^2", &x), 512.0);
    assert_eq!(ev("2**3**2", &x), 512.0);
    assert_eq!(ev("(2^3)^2", &x), 64.0);
    assert_eq!(ev("2^-1", &x), 0.5);
    assert_eq!(ev("-2^2", &x), -4.0);
    assert_eq!(ev("y^3", &x), -8.0);
    assert_eq!(ev("y^-2", &x), 0.25);
    assert_eq!(ev("1 + 2*x - y/4", &x), 1.0 + 6.0 + 0.5);
    assert_eq!(ev("x - y - 1", &x), 4.0);
    assert_eq!(ev("x / y / 2", &x), -0.75);
    assert_eq!(ev("2*x^2*y", &x), -36.0);
    assert_eq!(ev("--x", &x), 3.0);
    assert_eq!(ev("+x - -y", &x), 1.0);
    assert_eq!(ev("x*-y", &x), 6.0);
    assert_eq!(
        ev(".5 + 2.5 + 1e-3 + 2E1 + 3.", &x),
        0.5 + 2.5 + 1e-3 + 20.0 + 3.0
    );
    assert_eq!(ev("x^0.5", &x), 3f64.powf(0.5));
    assert_eq!(ev("x^y", &x), (-2.0 * 3f64.ln()).exp());
    assert_eq!(ev("pow(x, 2)", &x), 9.0);
    assert_eq!(ev(" ( ( x ) ) ", &x), 3.0);
    assert_eq!(ev("10 - x*2 + 1", &x), 5.0);
    assert_eq!(ev("12 / (x + 1)", &x), 3.0);
}

#[test]
fn functions_and_constants_match_std() {
    let a = 0.3_f64;
    let x = [a, -1.7];
    let cases: [(&str, f64); 26] = [
        ("sqrt(x)", a.sqrt()),
        ("exp(x)", a.exp()),
        ("ln(x)", a.ln()),
        ("log(x)", a.ln()),
        ("log10(x)", a.log10()),
        ("sin(x)", a.sin()),
        ("cos(x)", a.cos()),
        ("tan(x)", a.tan()),
        ("asin(x)", a.asin()),
        ("acos(x)", a.acos()),
        ("atan(x)", a.atan()),
        ("sinh(x)", a.sinh()),
        ("cosh(x)", a.cosh()),
        ("tanh(y)", (-1.7f64).tanh()),
        ("abs(y)", 1.7),
        ("Abs(y)", 1.7),
        ("min(x, y)", -1.7),
        ("Min(x, y)", -1.7),
        ("max(x, y)", a),
        ("Max(x, y)", a),
        ("hypot(x, y)", (a * a + 1.7 * 1.7).sqrt()),
        ("sign(y)", -1.0),
        ("sign(x)", 1.0),
        ("sign(x - x)", 0.0),
        ("pi", PI),
        ("E", E),
    ];
    for (text, want) in cases {
        let got = ev(text, &x);
        assert!(
            (got - want).abs() <= 4.0 * f64::EPSILON * want.abs(),
            "{text}: {got} vs {want}"
        );
    }
    // A user binding shadows the constants.
    let scope = Scope::new().value("pi", 3.0).value("E", 2.0);
    assert_eq!(
        Expr::compile("pi + E", &scope, "f").unwrap().constant(),
        Some(5.0)
    );
}

#[test]
fn atan2_matches_std_in_every_quadrant_with_exact_derivatives() {
    let e = Expr::compile("atan2(y, x)", &xy(), "f").unwrap();
    for (x0, y0) in [
        (1.0, 0.5),
        (0.5, 1.0),
        (-0.5, 1.0),
        (-1.0, 0.5),
        (-1.0, -0.5),
        (-0.5, -1.0),
        (0.5, -1.0),
        (1.0, -0.5),
        (0.0, 2.0),
        (0.0, -2.0),
        (-3.0, 0.0),
        (-3.0, -0.0),
        (3.0, 0.0),
    ] {
        let want = f64::atan2(y0, x0);
        let got = e.eval(&[x0, y0], 0.0);
        assert!(
            (got - want).abs() <= 2.0 * f64::EPSILON * want.abs().max(1.0),
            "({x0}, {y0})"
        );
        let r2 = x0 * x0 + y0 * y0;
        let dx = e.eval(&[Dual64::new(x0, 1.0), Dual64::from(y0)], Dual64::from(0.0));
        let dy = e.eval(&[Dual64::from(x0), Dual64::new(y0, 1.0)], Dual64::from(0.0));
        assert!(
            (dx.eps - (-y0 / r2)).abs() <= 1e-15,
            "d/dx at ({x0}, {y0}): {}",
            dx.eps
        );
        assert!(
            (dy.eps - (x0 / r2)).abs() <= 1e-15,
            "d/dy at ({x0}, {y0}): {}",
            dy.eps
        );
        // d²/dx² atan2(y, x) = 2 x y / r⁴.
        let xx = Dual2::new(Dual64::new(x0, 1.0), Dual64::new(1.0, 0.0));
        let yy = Dual2::from(y0);
        let d2 = e.eval(&[xx, yy], Dual2::from(0.0));
        assert!(
            (d2.eps.eps - 2.0 * x0 * y0 / (r2 * r2)).abs() <= 1e-14,
            "({x0}, {y0})"
        );
    }
    // The origin: the f64 value, derivative 0.
    let o = e.eval(
        &[Dual64::new(0.0, 1.0), Dual64::from(0.0)],
        Dual64::from(0.0),
    );
    assert_eq!((o.re, o.eps), (0.0, 0.0));
}

#[test]
fn derivatives_through_duals_are_exact() {
    let d = |text: &str, x0: f64, y0: f64| {
        let e = Expr::compile(text, &xy(), "f").unwrap();
        let gx = e.eval(&[Dual64::new(x0, 1.0), Dual64::from(y0)], Dual64::from(0.0));
        let gy = e.eval(&[Dual64::from(x0), Dual64::new(y0, 1.0)], Dual64::from(0.0));
        let second = e.eval(
            &[
                Dual2::new(Dual64::new(x0, 1.0), Dual64::new(1.0, 0.0)),
                Dual2::from(y0),
            ],
            Dual2::from(0.0),
        );
        (gx.eps, gy.eps, second.eps.eps)
    };
    let (x0, y0) = (1.5, -0.7);
    assert_eq!(d("x^3", x0, y0), (3.0 * x0 * x0, 0.0, 6.0 * x0));
    assert_eq!(d("y^3", x0, y0).1, 3.0 * y0 * y0);
    let (gx, gy, hxx) = d("sin(x)*y", x0, y0);
    assert_eq!((gx, gy, hxx), (x0.cos() * y0, x0.sin(), -x0.sin() * y0));
    let (gx, _, hxx) = d("sqrt(x)", x0, y0);
    assert!((gx - 0.5 / x0.sqrt()).abs() <= 2.0 * f64::EPSILON * gx);
    assert!((hxx - (-0.25 * x0.powf(-1.5))).abs() < 1e-15);
    let (gx, gy, _) = d("x^y", x0, y0);
    assert!((gx - y0 * x0.powf(y0 - 1.0)).abs() < 1e-15);
    assert!((gy - x0.powf(y0) * x0.ln()).abs() < 1e-15);
    assert_eq!(d("-x^2", x0, y0), (-2.0 * x0, 0.0, -2.0));
    assert_eq!(d("3/x", 2.0, y0).0, -0.75);
    assert_eq!(d("5 - x", 2.0, y0).0, -1.0);
    // Kinks: the derivative of the branch the real part picks.
    assert_eq!(d("abs(x)", 0.0, 0.0).0, 1.0);
    assert_eq!(d("abs(x)", -1.0, 0.0).0, -1.0);
    assert_eq!(d("min(x, y)", 1.0, 1.0), (1.0, 0.0, 0.0));
    assert_eq!(d("max(y, x)", 1.0, 1.0), (0.0, 1.0, 0.0));
    assert_eq!(d("sign(x)", 1.0, 0.0), (0.0, 0.0, 0.0));
    // tanh' = 1 - tanh², tanh'' = -2 tanh (1 - tanh²); no overflow far out.
    let (gx, _, hxx) = d("tanh(x)", x0, y0);
    let th = x0.tanh();
    assert!(
        (gx - (1.0 - th * th)).abs() < 1e-15 && (hxx + 2.0 * th * (1.0 - th * th)).abs() < 1e-15
    );
    let (gx, _, hxx) = d("tanh(x)", -0.4, y0);
    let th = (-0.4f64).tanh();
    assert!(
        (gx - (1.0 - th * th)).abs() < 1e-15 && (hxx + 2.0 * th * (1.0 - th * th)).abs() < 1e-15
    );
    assert_eq!(d("tanh(1000*x)", 1.0, 0.0), (0.0, 0.0, 0.0));
    assert_eq!(d("tanh(1000*x)", -1.0, 0.0), (0.0, 0.0, 0.0));
    let (gx, gy, _) = d("hypot(x, y)", 3.0, 4.0);
    assert!((gx - 0.6).abs() <= 2.0 * f64::EPSILON && (gy - 0.8).abs() <= 2.0 * f64::EPSILON);
}

#[test]
fn a_time_dependent_binding_is_substituted_with_its_exact_derivative() {
    let cx = Expr::compile("5 + 0.5*t", &Scope::new().time("t"), "obstacles.cx").unwrap();
    assert!(cx.uses_time() && cx.constant().is_none());
    let scope = Scope::with_states(&["px", "py"])
        .time("t")
        .expr("cx", &cx)
        .value("cy", 1.0)
        .value("r", 2.0);
    let b = Expr::compile("(px - cx)^2 + (py - cy)^2 - r^2", &scope, "b").unwrap();
    assert!(b.uses_time() && b.uses_state(0) && b.uses_state(1) && !b.uses_state(2));
    assert_eq!(b.min_states(), 2);
    let (px, py, t) = (7.0_f64, 3.0_f64, 2.0);
    let c = 5.0 + 0.5 * t;
    assert_eq!(
        b.eval(&[px, py], t),
        (px - c).powi(2) + (py - 1.0).powi(2) - 4.0
    );
    // d/dt = -(px - c), d²/dt² = 0.5.
    let tt = Dual2::new(Dual64::new(t, 1.0), Dual64::new(1.0, 0.0));
    let v = b.eval(&[Dual2::from(px), Dual2::from(py)], tt);
    assert_eq!(v.re.eps, -(px - c));
    assert_eq!(v.eps.eps, 0.5);
    // A constant binding folds away.
    let five = Expr::compile("2 + 3", &Scope::new(), "c").unwrap();
    let scope = Scope::with_states(&["px"]).expr("cx", &five);
    let e = Expr::compile("px - cx", &scope, "b").unwrap();
    assert_eq!(e.ops, vec![Op::StateAddC(0, -5.0)]);
    let k = Expr::compile("2*cx", &scope, "b").unwrap();
    assert_eq!(k.constant(), Some(10.0));
    // Chains of substitutions.
    let cy = Expr::compile("cx*t", &Scope::new().time("t").expr("cx", &cx), "cy").unwrap();
    assert_eq!(cy.eval::<f64>(&[], 2.0), 12.0);
}

#[test]
fn constants_fold_and_programs_fuse() {
    let scope = Scope::with_states(&["px", "py", "v"])
        .time("t")
        .value("cx", 1.0)
        .value("cy", 2.0)
        .value("r", 0.5)
        .value("f0", 0.1)
        .value("f1", 5.0)
        .value("f2", 0.25)
        .value("m", 1650.0);
    let c = |text: &str| Expr::compile(text, &scope, "f").unwrap();
    assert_eq!(c("2*pi*r").constant(), Some(2.0 * PI * 0.5));
    assert_eq!(c("sqrt(cx^2 + cy^2)").constant(), Some(5f64.sqrt()));
    assert_eq!(c("0*px").constant(), None);
    assert_eq!(c("t - t").constant(), None);
    assert!(!c("cx + 1").uses_time() && c("cx + t").uses_time());
    let disk = c("(px - cx)^2 + (py - cy)^2 - r^2");
    assert_eq!(
        disk.ops,
        vec![
            Op::StateAddC(0, -1.0),
            Op::Square,
            Op::StateAddC(1, -2.0),
            Op::Square,
            Op::Arith(Arith::Add),
            Op::AddC(-0.25),
        ]
    );
    assert_eq!(disk.stack_depth(), 2);
    let drag = c("-(f0 + f1*v + f2*v^2)/m");
    assert_eq!(
        drag.ops,
        vec![
            Op::StateMulC(2, 5.0),
            Op::AddC(0.1),
            Op::State(2),
            Op::Square,
            Op::MulC(0.25),
            Op::Arith(Arith::Add),
            Op::DivC(-1650.0),
        ]
    );
    let v = 20.0;
    assert_eq!(
        drag.eval(&[0.0, 0.0, v], 0.0),
        -(0.1 + 5.0 * v + 0.25 * v * v) / 1650.0
    );
    assert_eq!(
        c("px*py").ops,
        vec![Op::State(0), Op::ArithState(Arith::Mul, 1)]
    );
    assert_eq!(c("2 - px").ops, vec![Op::State(0), Op::CSub(2.0)]);
    assert_eq!(c("--sin(px)").ops, vec![Op::State(0), Op::F1(Func1::Sin)]);
    assert_eq!(c("px^1").ops, vec![Op::State(0)]);
    assert_eq!(c("pow(px, 3)").ops, vec![Op::State(0), Op::Powi(3)]);
    assert_eq!(c("px^(1/2)").ops, vec![Op::State(0), Op::Powf(0.5)]);
    assert_eq!(c("1 + 2").text(), "1 + 2");
    assert_eq!(c("1 + 2").to_string(), "1 + 2");
}

#[test]
fn sums_of_many_terms_stay_shallow() {
    // Sethi–Ullman ordering: a right-nested sum needs two slots, not twenty.
    let terms: Vec<String> = (0..20).map(|i| format!("sin(x*{i})")).collect();
    let right = terms.iter().rev().fold(String::new(), |acc, t| {
        if acc.is_empty() {
            t.clone()
        } else {
            format!("{t} + ({acc})")
        }
    });
    let e = Expr::compile(&right, &xy(), "f").unwrap();
    assert_eq!(e.stack_depth(), 2);
    let want: f64 = (0..20).map(|i| (0.3 * f64::from(i)).sin()).sum();
    assert!((e.eval(&[0.3, 0.0], 0.0) - want).abs() < 1e-13);
}

#[test]
fn unknown_symbols_list_the_known_names_and_suggest() {
    let scope = Scope::with_states(&["px", "py", "vx", "vy"])
        .time("t")
        .value("cx", 1.0);
    let e = err("vz + 1", &scope);
    assert_message(&e, "vz + 1", 1, "unknown symbol `vz`");
    assert!(
        e.to_string().contains("(known: px, py, vx, vy, t, cx)"),
        "{e}"
    );
    assert!(e.to_string().contains("did you mean `vx`?"), "{e}");
    let e = err("px + sinx", &scope);
    assert_message(
        &e,
        "px + sinx",
        6,
        "unknown symbol `sinx`, did you mean `sin(...)`?",
    );
    let e = err("2*PX", &scope);
    assert_message(&e, "2*PX", 3, "did you mean `px`?");
    let e = err("quux", &Scope::new());
    assert_message(&e, "quux", 1, "unknown symbol `quux` (known: none)");
    let e = err("sin + 1", &scope);
    assert_message(
        &e,
        "sin + 1",
        1,
        "`sin` is a function: call it as `sin(...)`",
    );
}

#[test]
fn unknown_functions_and_arity_are_reported() {
    let s = xy();
    let e = err("1 + sinn(x)", &s);
    assert_message(
        &e,
        "1 + sinn(x)",
        5,
        "unknown function `sinn`, did you mean `sin`?",
    );
    assert!(e.to_string().contains("functions: sqrt, exp"), "{e}");
    let e = err("x(2)", &s);
    assert_message(&e, "x(2)", 1, "unknown function `x`");
    let e = err("atan2(x)", &s);
    assert_message(&e, "atan2(x)", 1, "`atan2` takes 2 arguments, found 1");
    let e = err("y + sin(x, y)", &s);
    assert_message(&e, "y + sin(x, y)", 5, "`sin` takes 1 argument, found 2");
    let e = err("exp()", &s);
    assert_message(&e, "exp()", 1, "`exp` takes 1 argument, found 0");
}

#[test]
fn syntax_errors_say_what_and_where() {
    let s = xy();
    let cases: [(&str, usize, &str); 14] = [
        ("", 1, "empty expression"),
        ("   ", 1, "empty expression"),
        ("x +", 4, "found end of input"),
        ("x + * y", 5, "expected a number, a name or `(`, found `*`"),
        (
            "(x + 1",
            7,
            "missing `)` for the `(` at column 1, found end of input",
        ),
        ("x + 1)", 6, "unmatched `)`; trailing input `)`"),
        ("2 x", 3, "implicit multiplication is not supported"),
        ("x y + 1", 3, "trailing input `y + 1`"),
        (
            "min(x y)",
            7,
            "expected `,` or `)` closing the call of `min` opened at column 4",
        ),
        ("x $ y", 3, "unexpected character `$`"),
        ("x + ψ", 5, "unexpected character `ψ`"),
        ("1e + x", 1, "malformed number `1e`"),
        ("x ^^ 2", 4, "found `^`"),
        ("atan2(x,)", 9, "found `)`"),
    ];
    for (text, column, what) in cases {
        let e = err(text, &s);
        assert!(matches!(e, ExprError::Syntax { .. }), "{text}: {e:?}");
        assert_message(&e, text, column, what);
    }
}

#[test]
fn non_finite_constants_are_rejected() {
    let s = xy().value("big", f64::INFINITY);
    let e = err("x + 1/0", &s);
    assert_message(
        &e,
        "x + 1/0",
        5,
        "constant `1/0` is inf, not a finite number",
    );
    let e = err("x*(2 - sqrt(-1))", &s);
    assert_message(&e, "x*(2 - sqrt(-1))", 8, "constant `sqrt(-1)` is NaN");
    let e = err("1e999 * x", &s);
    assert_message(&e, "1e999 * x", 1, "literal `1e999` is inf");
    let e = err("x - big", &s);
    assert_message(&e, "x - big", 5, "parameter `big` is inf");
    let e = err("ln(0)", &s);
    assert_message(&e, "ln(0)", 1, "constant `ln(0)` is -inf");
    // Not folded: depends on x, so may be finite.
    assert!(Expr::compile("1/x", &s, "f").is_ok());
}

#[test]
fn too_deep_expressions_are_rejected_not_overflowed() {
    let s = xy();
    let tower = vec!["x"; 40].join("^");
    let e = err(&tower, &s);
    assert!(
        matches!(
            e,
            ExprError::TooDeep {
                limit: MAX_STACK,
                ..
            }
        ),
        "{e:?}"
    );
    assert!(
        e.to_string()
            .contains("expression too deep (more than 32 stack slots)"),
        "{e}"
    );
    assert!(e.to_string().starts_with("f[2]: column "), "{e}");
    let parens = format!("{}x{}", "(".repeat(10_000), ")".repeat(10_000));
    let e = err(&parens, &s);
    assert_message(&e, &parens, MAX_NESTING + 1, "more than 200 nesting levels");
    let minus = format!("{}x", "-".repeat(100_000));
    assert!(matches!(err(&minus, &s), ExprError::TooDeep { .. }));
    let long_sum = vec!["x"; 100_000].join("+");
    assert!(matches!(err(&long_sum, &s), ExprError::TooDeep { .. }));
    // Just within the limits.
    let ok = vec!["x"; 30].join("^");
    assert!(Expr::compile(&ok, &s, "f").is_ok());
    let ok = vec!["x"; 150].join("+");
    assert_eq!(
        Expr::compile(&ok, &s, "f").unwrap().eval(&[1.0, 0.0], 0.0),
        150.0
    );
}

/// A random expression over `x0, x1, t`, parameter `k`, and constants.
#[derive(Clone, Debug)]
enum Gen {
    Num(f64),
    Var(usize),
    Time,
    K,
    Neg(Box<Gen>),
    Bin(char, Box<Gen>, Box<Gen>),
    IntPow(Box<Gen>, i32),
    F1(&'static str, Box<Gen>),
    F2(&'static str, Box<Gen>, Box<Gen>),
}

const K: f64 = 1.25;

impl Gen {
    fn constant(&self) -> bool {
        match self {
            Gen::Num(_) | Gen::K => true,
            Gen::Var(_) | Gen::Time => false,
            Gen::Neg(a) | Gen::IntPow(a, _) | Gen::F1(_, a) => a.constant(),
            Gen::Bin(_, a, b) | Gen::F2(_, a, b) => a.constant() && b.constant(),
        }
    }

    /// Fully parenthesised text, with `^` or `**` and spacing chosen by `style`.
    fn print(&self, style: u32) -> String {
        let pow = if style.is_multiple_of(2) { "^" } else { "**" };
        let sp = if style.is_multiple_of(3) { " " } else { "" };
        match self {
            Gen::Num(v) if *v < 0.0 => format!("(-{})", -v),
            Gen::Num(v) => format!("{v}"),
            Gen::Var(i) => format!("x{i}"),
            Gen::Time => "t".into(),
            Gen::K => "k".into(),
            Gen::Neg(a) => format!("(-{})", a.print(style)),
            Gen::Bin('^', a, b) => format!("({}{sp}{pow}{sp}{})", a.print(style), b.print(style)),
            Gen::Bin(op, a, b) => format!("({}{sp}{op}{sp}{})", a.print(style), b.print(style)),
            Gen::IntPow(a, n) if *n < 0 => format!("({}{pow}({n}))", a.print(style)),
            Gen::IntPow(a, n) => format!("({}{pow}{n})", a.print(style)),
            Gen::F1(f, a) => format!("{f}({})", a.print(style)),
            Gen::F2(f, a, b) => format!("{f}({},{sp}{})", a.print(style), b.print(style)),
        }
    }

    /// Every subexpression is finite at `(x, t)`.
    fn finite_throughout(&self, x: &[f64], t: f64) -> bool {
        self.eval(x, t).is_finite()
            && match self {
                Gen::Num(_) | Gen::Var(_) | Gen::Time | Gen::K => true,
                Gen::Neg(a) | Gen::IntPow(a, _) | Gen::F1(_, a) => a.finite_throughout(x, t),
                Gen::Bin(_, a, b) | Gen::F2(_, a, b) => {
                    a.finite_throughout(x, t) && b.finite_throughout(x, t)
                }
            }
    }

    /// The naive recursive oracle on `f64`.
    fn eval(&self, x: &[f64], t: f64) -> f64 {
        match self {
            Gen::Num(v) => *v,
            Gen::Var(i) => x[*i],
            Gen::Time => t,
            Gen::K => K,
            Gen::Neg(a) => -a.eval(x, t),
            Gen::Bin(op, a, b) => {
                let (p, q) = (a.eval(x, t), b.eval(x, t));
                match op {
                    '+' => p + q,
                    '-' => p - q,
                    '*' => p * q,
                    '/' => p / q,
                    // A constant exponent: powi when integral, else powf; else exp(q ln p).
                    _ if b.constant() && q.fract() == 0.0 && q.abs() < 1e9 => p.powi(q as i32),
                    _ if b.constant() => p.powf(q),
                    _ => (q * p.ln()).exp(),
                }
            }
            Gen::IntPow(a, n) => a.eval(x, t).powi(*n),
            Gen::F1(f, a) => {
                let v = a.eval(x, t);
                match *f {
                    "sin" => v.sin(),
                    "cos" => v.cos(),
                    "atan" => v.atan(),
                    "tanh" => v.tanh(),
                    "abs" => v.abs(),
                    "sqrt" => v.sqrt(),
                    _ => unreachable!(),
                }
            }
            Gen::F2(f, a, b) => {
                let (p, q) = (a.eval(x, t), b.eval(x, t));
                match *f {
                    "atan2" => p.atan2(q),
                    "min" if p.is_nan() || q.is_nan() => f64::NAN,
                    "max" if p.is_nan() || q.is_nan() => f64::NAN,
                    "min" => p.min(q),
                    "max" => p.max(q),
                    "hypot" => (p * p + q * q).sqrt(),
                    _ => unreachable!(),
                }
            }
        }
    }
}

fn gen_strategy() -> impl Strategy<Value = Gen> {
    let leaf = prop_oneof![
        (-4.0f64..4.0).prop_map(|v| Gen::Num((v * 8.0).round() / 8.0)),
        (0usize..2).prop_map(Gen::Var),
        Just(Gen::Time),
        Just(Gen::K),
    ];
    leaf.prop_recursive(5, 48, 2, |inner| {
        prop_oneof![
            inner.clone().prop_map(|a| Gen::Neg(Box::new(a))),
            (
                prop::sample::select(vec!['+', '-', '*', '/', '^']),
                inner.clone(),
                inner.clone()
            )
                .prop_map(|(o, a, b)| Gen::Bin(o, Box::new(a), Box::new(b))),
            (inner.clone(), -3i32..5).prop_map(|(a, n)| Gen::IntPow(Box::new(a), n)),
            (
                prop::sample::select(vec!["sin", "cos", "atan", "tanh", "abs", "sqrt"]),
                inner.clone()
            )
                .prop_map(|(f, a)| Gen::F1(f, Box::new(a))),
            (
                prop::sample::select(vec!["atan2", "min", "max", "hypot"]),
                inner.clone(),
                inner
            )
                .prop_map(|(f, a, b)| Gen::F2(f, Box::new(a), Box::new(b))),
        ]
    })
}

fn close(a: f64, b: f64) -> bool {
    (a.is_nan() && b.is_nan()) || a == b || (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    /// Compiled programs (folded, fused, reordered) evaluate like the naive
    /// recursive oracle, on `f64` and as the real part of a dual.
    #[test]
    fn programs_evaluate_like_the_naive_oracle(
        g in gen_strategy(),
        style in 0u32..6,
        x0 in -3.0f64..3.0,
        x1 in -3.0f64..3.0,
        t in 0.0f64..2.0,
    ) {
        let text = g.print(style);
        let scope = Scope::with_states(&["x0", "x1"]).time("t").value("k", K);
        match Expr::compile(&text, &scope, "p") {
            Ok(e) => {
                let want = g.eval(&[x0, x1], t);
                let got = e.eval(&[x0, x1], t);
                prop_assert!(close(got, want), "{text}: {got} vs {want}");
                let dual = e.eval(&[Dual64::new(x0, 1.0), Dual64::from(x1)], Dual64::from(t));
                // num-dual's own `powi` and `/` may round differently, and give
                // NaN where `f64` gives inf (`0^-1`): compare finite values.
                if g.finite_throughout(&[x0, x1], t) {
                    prop_assert!(close(dual.re, want), "{text}: dual {} vs {want}", dual.re);
                }
                prop_assert_eq!(e.constant().is_some(), g.constant());
            }
            // Only a constant subexpression folding to inf/NaN may fail.
            Err(ExprError::NonFinite { what: "constant", .. }) => {}
            Err(e) => prop_assert!(false, "{text}: {e}"),
        }
    }

    /// Arbitrary text never panics the compiler, and what compiles evaluates.
    #[test]
    fn arbitrary_text_never_panics(text in "[-+*/^(),. 0-9eExyt_a-z]{0,40}") {
        let scope = Scope::with_states(&["x", "y"]).time("t");
        if let Ok(e) = Expr::compile(&text, &scope, "fuzz") {
            let _ = e.eval(&[0.5, -0.5], 0.25);
            prop_assert!(e.stack_depth() >= 1 && e.stack_depth() <= MAX_STACK);
        }
    }

    #[test]
    fn any_unicode_never_panics(text in "\\PC{0,30}") {
        let scope = Scope::with_states(&["x"]);
        if let Err(e) = Expr::compile(&text, &scope, "fuzz") {
            prop_assert!(e.to_string().starts_with("fuzz: column "));
        }
    }
}

#[test]
fn a_compiled_vector_field_rounds_as_f_plus_g_u_entry_by_entry() {
    // ACC's drift and a unicycle-like actuation (state-dependent, zero and
    // negated entries), against `f_i` then `+= g_ij u_j` in the order of `j`.
    let scope = Scope::with_states(&["v", "z", "th"])
        .value("m", 1650.0)
        .value("v0", 14.0);
    let c = |text: &str| Expr::compile(text, &scope, "f").unwrap();
    let f = [c("-(v*v*0.25 + v*5 + 0.1)/m"), c("-v + v0"), c("0")];
    let g = [
        c("1/m"),
        c("0"),
        c("0"),
        c("-cos(th)"),
        c("sin(th)*v"),
        c("1"),
    ];
    let field = ExprVector::affine_field(&f, &g, 2).unwrap();
    assert_eq!(field.len(), 3);
    // The g u terms fuse: one instruction each where g_ij is a constant.
    assert!(field.ops.contains(&Op::AddStateMulC(3, 1.0 / 1650.0)));
    assert!(field.ops.contains(&Op::CSub(14.0)));
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..2000 {
        let x: [f64; 3] = std::array::from_fn(|_| rng.random_range(-30.0..30.0));
        let u: [f64; 2] = std::array::from_fn(|_| rng.random_range(-1e4..1e4));
        let input = [x[0], x[1], x[2], u[0], u[1]];
        let mut out = [0.0; 3];
        field.eval_into(&input, 0.0, &mut out);
        for i in 0..3 {
            let mut want = f[i].eval(&x, 0.0);
            for j in 0..2 {
                want += g[i * 2 + j].eval(&x, 0.0) * u[j];
            }
            assert_eq!(out[i], want, "entry {i} at {x:?}, {u:?}");
        }
    }
    // Shapes that disagree are refused, not read out of bounds.
    assert!(ExprVector::affine_field(&f, &g[..5], 2).is_none());
}
