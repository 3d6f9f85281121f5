//! The lowered tree (names resolved, constants folded) and the flat postfix
//! program it compiles to, with the stack machine that runs it.

use crate::core::system::Scalar;

/// Largest operand stack a program may need (checked at compile time).
pub const MAX_STACK: usize = 32;

/// Functions of one argument.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Func1 {
    Sqrt,
    Exp,
    Ln,
    Log10,
    Sin,
    Cos,
    Tan,
    Asin,
    Acos,
    Atan,
    Sinh,
    Cosh,
    Tanh,
    Abs,
    Sign,
}

/// Functions of two arguments.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Func2 {
    Atan2,
    Min,
    Max,
    Hypot,
    /// `a^b` for a non-constant `b`: `exp(b ln a)`.
    Pow,
}

/// The functions a call may name, with their arity.
pub(crate) fn lookup_function(name: &str) -> Option<Callee> {
    use Callee::{One, Two};
    Some(match name {
        "sqrt" => One(Func1::Sqrt),
        "exp" => One(Func1::Exp),
        "ln" | "log" => One(Func1::Ln),
        "log10" => One(Func1::Log10),
        "sin" => One(Func1::Sin),
        "cos" => One(Func1::Cos),
        "tan" => One(Func1::Tan),
        "asin" => One(Func1::Asin),
        "acos" => One(Func1::Acos),
        "atan" => One(Func1::Atan),
        "sinh" => One(Func1::Sinh),
        "cosh" => One(Func1::Cosh),
        "tanh" => One(Func1::Tanh),
        "abs" | "Abs" => One(Func1::Abs),
        "sign" => One(Func1::Sign),
        "atan2" => Two(Func2::Atan2),
        "min" | "Min" => Two(Func2::Min),
        "max" | "Max" => Two(Func2::Max),
        "hypot" => Two(Func2::Hypot),
        "pow" => Callee::Power,
        _ => return None,
    })
}

/// Every function name, for messages.
pub(crate) const FUNCTION_NAMES: [&str; 24] = [
    "sqrt", "exp", "ln", "log", "log10", "sin", "cos", "tan", "asin", "acos", "atan", "atan2",
    "sinh", "cosh", "tanh", "abs", "Abs", "min", "Min", "max", "Max", "pow", "hypot", "sign",
];

/// What a function name calls.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Callee {
    One(Func1),
    Two(Func2),
    /// `pow(a, b)`, the same as `a^b`.
    Power,
}

/// `f(a)` on any scalar; also the constant folder's arithmetic. Out of
/// line: keeps the machine's loop small (measured faster on nested duals).
#[inline(never)]
pub(crate) fn apply1<S: Scalar>(f: Func1, a: S) -> S {
    match f {
        Func1::Sqrt => a.sqrt(),
        Func1::Exp => a.exp(),
        Func1::Ln => a.ln(),
        Func1::Log10 => a.log10(),
        Func1::Sin => a.sin(),
        Func1::Cos => a.cos(),
        Func1::Tan => a.tan(),
        Func1::Asin => a.asin(),
        Func1::Acos => a.acos(),
        Func1::Atan => a.atan(),
        Func1::Sinh => a.sinh(),
        Func1::Cosh => a.cosh(),
        Func1::Tanh => tanh(a),
        // Chosen by the real part: the derivative is +1 at 0 (the right derivative).
        Func1::Abs => {
            if a.re() < 0.0 {
                -a
            } else {
                a
            }
        }
        Func1::Sign => S::from(sign(a.re())),
    }
}

/// `tanh(a)` through `exp(-2|a|) <= 1`: no `inf / inf` for large `|a|` on
/// duals (num-dual's `sinh / cosh` overflows past `|a| ≈ 710`).
#[inline]
fn tanh<S: Scalar>(a: S) -> S {
    if a.re() >= 0.0 {
        let e = (a * -2.0).exp();
        (-e + 1.0) / (e + 1.0)
    } else {
        let e = (a * 2.0).exp();
        (e - 1.0) / (e + 1.0)
    }
}

/// `1`, `-1`, `0` (for `±0`), NaN for NaN.
pub(crate) fn sign(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else if v == 0.0 {
        0.0
    } else {
        f64::NAN
    }
}

/// `f(a, b)` on any scalar (out of line, as [`apply1`]).
#[inline(never)]
pub(crate) fn apply2<S: Scalar>(f: Func2, a: S, b: S) -> S {
    match f {
        Func2::Atan2 => atan2(a, b),
        // Chosen by the real part; at a tie the first argument (and its
        // derivative) wins; a NaN in either argument is the result.
        Func2::Min => {
            let (ar, br) = (a.re(), b.re());
            if br < ar || br.is_nan() { b } else { a }
        }
        Func2::Max => {
            let (ar, br) = (a.re(), b.re());
            if br > ar || br.is_nan() { b } else { a }
        }
        Func2::Hypot => (a * a + b * b).sqrt(),
        Func2::Pow => (b * a.ln()).exp(),
    }
}

/// `atan2(y, x)` with derivatives of every order exact away from the origin:
/// `atan(y/x)` shifted by `±pi` where `|x| >= |y|`, else `±pi/2 - atan(x/y)`
/// (so the quotient never blows up). At the origin: the `f64` value, derivative 0.
#[inline]
pub(crate) fn atan2<S: Scalar>(y: S, x: S) -> S {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (yr, xr) = (y.re(), x.re());
    if yr == 0.0 && xr == 0.0 {
        return S::from(yr.atan2(xr));
    }
    if xr.abs() >= yr.abs() {
        let a = (y / x).atan();
        if xr > 0.0 {
            a
        } else if yr.is_sign_negative() {
            a - PI
        } else {
            a + PI
        }
    } else {
        let a = -(x / y).atan();
        if yr > 0.0 {
            a + FRAC_PI_2
        } else {
            a - FRAC_PI_2
        }
    }
}

/// Binary arithmetic.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Arith {
    Add,
    Sub,
    Mul,
    Div,
}

impl Arith {
    #[inline(always)]
    fn apply<S: Scalar>(self, a: S, b: S) -> S {
        match self {
            Arith::Add => a + b,
            Arith::Sub => a - b,
            Arith::Mul => a * b,
            Arith::Div => a / b,
        }
    }
}

/// A lowered node: names resolved, constants folded; `col` (0-based) for errors.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Node {
    pub kind: Kind,
    pub col: usize,
}

/// Kinds of lowered nodes.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Kind {
    Const(f64),
    State(u32),
    Time,
    Neg(Box<Node>),
    Arith(Arith, Box<Node>, Box<Node>),
    Powi(Box<Node>, i32),
    Powf(Box<Node>, f64),
    F1(Func1, Box<Node>),
    F2(Func2, Box<Node>, Box<Node>),
}

impl Node {
    /// The constant value, if this node is one.
    pub fn constant(&self) -> Option<f64> {
        match self.kind {
            Kind::Const(c) => Some(c),
            _ => None,
        }
    }
}

/// One instruction of the stack machine. `top` is the top of the stack,
/// `x[i]` a state; fused forms save a push and a pop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Op {
    Const(f64),
    State(u32),
    Time,
    /// Push `x[i] + c`.
    StateAddC(u32, f64),
    /// Push `x[i] * c`.
    StateMulC(u32, f64),
    /// `top = top + x[i] * c` (a term `g_ij u_j` of a vector field, a
    /// weighted sum): a push, a multiplication and an addition in one.
    AddStateMulC(u32, f64),
    /// Pop `b`, then `top = top ∘ b`.
    Arith(Arith),
    /// `top = top + c` (`top - c` is `top + (-c)`, exactly).
    AddC(f64),
    /// `top = top * c`.
    MulC(f64),
    /// `top = top / c`.
    DivC(f64),
    /// `top = c - top`.
    CSub(f64),
    /// `top = c / top`.
    CDiv(f64),
    /// `top = top ∘ x[i]`.
    ArithState(Arith, u32),
    Neg,
    /// `top = top * top` (`x^2`, the commonest power).
    Square,
    Powi(i32),
    Powf(f64),
    F1(Func1),
    F2(Func2),
    /// `out[i] = top`, and the stack is empty again: ends one output of an
    /// [`super::ExprVector`].
    Store(u32),
}

/// Emits `node` into `ops`; returns the stack depth it needs, or the column
/// where it exceeds [`MAX_STACK`].
pub(crate) fn emit(node: &Node, ops: &mut Vec<Op>) -> Result<usize, usize> {
    let depth = match &node.kind {
        Kind::Const(c) => {
            push(ops, Op::Const(*c));
            1
        }
        Kind::State(i) => {
            push(ops, Op::State(*i));
            1
        }
        Kind::Time => {
            push(ops, Op::Time);
            1
        }
        Kind::Neg(a) => {
            let d = emit(a, ops)?;
            push(ops, Op::Neg);
            d
        }
        Kind::Powi(a, n) => {
            let d = emit(a, ops)?;
            push(ops, if *n == 2 { Op::Square } else { Op::Powi(*n) });
            d
        }
        Kind::Powf(a, p) => {
            let d = emit(a, ops)?;
            push(ops, Op::Powf(*p));
            d
        }
        Kind::F1(f, a) => {
            let d = emit(a, ops)?;
            push(ops, Op::F1(*f));
            d
        }
        Kind::Arith(op, a, b) => emit_arith(*op, a, b, ops)?,
        Kind::F2(f, a, b) => {
            let da = emit(a, ops)?;
            let db = emit(b, ops)?;
            push(ops, Op::F2(*f));
            da.max(db + 1)
        }
    };
    if depth > MAX_STACK {
        return Err(node.col);
    }
    Ok(depth)
}

fn emit_arith(op: Arith, a: &Node, b: &Node, ops: &mut Vec<Op>) -> Result<usize, usize> {
    let commutes = matches!(op, Arith::Add | Arith::Mul);
    // `a ∘ c`.
    if let Some(c) = b.constant() {
        let d = emit(a, ops)?;
        push(
            ops,
            match op {
                Arith::Add => Op::AddC(c),
                Arith::Sub => Op::AddC(-c),
                Arith::Mul => Op::MulC(c),
                Arith::Div => Op::DivC(c),
            },
        );
        return Ok(d);
    }
    // `c ∘ b`.
    if let Some(c) = a.constant() {
        let d = emit(b, ops)?;
        push(
            ops,
            match op {
                Arith::Add => Op::AddC(c),
                Arith::Sub => Op::CSub(c),
                Arith::Mul => Op::MulC(c),
                Arith::Div => Op::CDiv(c),
            },
        );
        return Ok(d);
    }
    // `a ∘ x[i]`, and `x[i] ∘ b` when `∘` commutes (exact in IEEE arithmetic).
    if let Kind::State(i) = b.kind {
        let d = emit(a, ops)?;
        push(ops, Op::ArithState(op, i));
        return Ok(d);
    }
    if let (Kind::State(i), true) = (&a.kind, commutes) {
        let d = emit(b, ops)?;
        push(ops, Op::ArithState(op, *i));
        return Ok(d);
    }
    // Sethi–Ullman: the deeper operand first when the order does not matter.
    let (first, second) = if commutes && depth_of(b) > depth_of(a) {
        (b, a)
    } else {
        (a, b)
    };
    let d1 = emit(first, ops)?;
    let d2 = emit(second, ops)?;
    push(ops, Op::Arith(op));
    Ok(d1.max(d2 + 1))
}

/// The stack depth `node` needs, as [`emit`] counts it (fusing never changes it).
fn depth_of(node: &Node) -> usize {
    match &node.kind {
        Kind::Const(_) | Kind::State(_) | Kind::Time => 1,
        Kind::Neg(a) | Kind::Powi(a, _) | Kind::Powf(a, _) | Kind::F1(_, a) => depth_of(a),
        Kind::F2(_, a, b) => depth_of(a).max(depth_of(b) + 1),
        Kind::Arith(op, a, b) => {
            let commutes = matches!(op, Arith::Add | Arith::Mul);
            if b.constant().is_some() || matches!(b.kind, Kind::State(_)) {
                depth_of(a)
            } else if a.constant().is_some() || (commutes && matches!(a.kind, Kind::State(_))) {
                depth_of(b)
            } else {
                let (da, db) = (depth_of(a), depth_of(b));
                if commutes && db > da {
                    db.max(da + 1)
                } else {
                    da.max(db + 1)
                }
            }
        }
    }
}

/// Appends `op`, fusing it with the previous instruction where exact.
fn push(ops: &mut Vec<Op>, op: Op) {
    match (ops.last().copied(), op) {
        (Some(Op::State(i)), Op::AddC(c)) => {
            ops.pop();
            ops.push(Op::StateAddC(i, c));
        }
        (Some(Op::State(i)), Op::MulC(c)) => {
            ops.pop();
            ops.push(Op::StateMulC(i, c));
        }
        (Some(Op::StateMulC(i, c)), Op::Arith(Arith::Add)) => {
            ops.pop();
            ops.push(Op::AddStateMulC(i, c));
        }
        // `a - x c = a + x (-c)`, exactly.
        (Some(Op::StateMulC(i, c)), Op::Arith(Arith::Sub)) => {
            ops.pop();
            ops.push(Op::AddStateMulC(i, -c));
        }
        // `-a + c` is `c - a` ([`Op::CSub`]).
        (Some(Op::Neg), Op::AddC(c)) => {
            ops.pop();
            ops.push(Op::CSub(c));
        }
        // `(-a) * c = a * (-c)` and `(-a) / c = a / (-c)`, exactly.
        (Some(Op::Neg), Op::MulC(c)) => {
            ops.pop();
            push(ops, Op::MulC(-c));
        }
        (Some(Op::Neg), Op::DivC(c)) => {
            ops.pop();
            push(ops, Op::DivC(-c));
        }
        _ => ops.push(op),
    }
}

/// Rebuilds the lowered tree of a program (to substitute it into another
/// expression); every node gets column `col`. `None` for a malformed program.
pub(crate) fn to_node(ops: &[Op], col: usize) -> Option<Node> {
    let leaf = |kind| Node { kind, col };
    let bx = Box::new;
    let mut st: Vec<Node> = Vec::new();
    for op in ops {
        let node = match *op {
            Op::Const(c) => leaf(Kind::Const(c)),
            Op::State(i) => leaf(Kind::State(i)),
            Op::Time => leaf(Kind::Time),
            Op::StateAddC(i, c) => leaf(Kind::Arith(
                Arith::Add,
                bx(leaf(Kind::State(i))),
                bx(leaf(Kind::Const(c))),
            )),
            Op::StateMulC(i, c) => leaf(Kind::Arith(
                Arith::Mul,
                bx(leaf(Kind::State(i))),
                bx(leaf(Kind::Const(c))),
            )),
            Op::AddStateMulC(i, c) => leaf(Kind::Arith(
                Arith::Add,
                bx(st.pop()?),
                bx(leaf(Kind::Arith(
                    Arith::Mul,
                    bx(leaf(Kind::State(i))),
                    bx(leaf(Kind::Const(c))),
                ))),
            )),
            Op::Arith(a) => {
                let b = st.pop()?;
                let t = st.pop()?;
                leaf(Kind::Arith(a, bx(t), bx(b)))
            }
            Op::AddC(c) => leaf(Kind::Arith(
                Arith::Add,
                bx(st.pop()?),
                bx(leaf(Kind::Const(c))),
            )),
            Op::MulC(c) => leaf(Kind::Arith(
                Arith::Mul,
                bx(st.pop()?),
                bx(leaf(Kind::Const(c))),
            )),
            Op::DivC(c) => leaf(Kind::Arith(
                Arith::Div,
                bx(st.pop()?),
                bx(leaf(Kind::Const(c))),
            )),
            Op::CSub(c) => leaf(Kind::Arith(
                Arith::Sub,
                bx(leaf(Kind::Const(c))),
                bx(st.pop()?),
            )),
            Op::CDiv(c) => leaf(Kind::Arith(
                Arith::Div,
                bx(leaf(Kind::Const(c))),
                bx(st.pop()?),
            )),
            Op::ArithState(a, i) => leaf(Kind::Arith(a, bx(st.pop()?), bx(leaf(Kind::State(i))))),
            Op::Neg => leaf(Kind::Neg(bx(st.pop()?))),
            Op::Square => leaf(Kind::Powi(bx(st.pop()?), 2)),
            Op::Powi(n) => leaf(Kind::Powi(bx(st.pop()?), n)),
            Op::Powf(p) => leaf(Kind::Powf(bx(st.pop()?), p)),
            Op::F1(f) => leaf(Kind::F1(f, bx(st.pop()?))),
            Op::F2(f) => {
                let b = st.pop()?;
                let a = st.pop()?;
                leaf(Kind::F2(f, bx(a), bx(b)))
            }
            Op::Store(_) => return None,
        };
        st.push(node);
    }
    let root = st.pop()?;
    st.is_empty().then_some(root)
}

/// `a^n` by multiplication for small `n` (`f64::powi` and num-dual's are out of line).
#[inline]
fn powi<S: Scalar>(a: S, n: i32) -> S {
    match n {
        3 => a * a * a,
        4 => {
            let b = a * a;
            b * b
        }
        -1 => a.recip(),
        _ => a.powi(n),
    }
}

/// Runs `ops` with a stack of `D - 1` slots plus the top in a register;
/// [`Op::Store`] writes into `out`.
///
/// `ops` was checked to need at most `D` slots and to leave exactly one value
/// (a single expression) or to end each output with a store (a vector).
#[inline(always)]
pub(crate) fn run<S: Scalar, const D: usize>(ops: &[Op], x: &[S], t: S, out: &mut [S]) -> S {
    let zero = S::from(0.0);
    let mut stack = [zero; D];
    let mut sp = 0usize;
    let mut top = zero;
    for op in ops {
        match *op {
            Op::Const(c) => {
                stack[sp] = top;
                sp += 1;
                top = S::from(c);
            }
            Op::State(i) => {
                stack[sp] = top;
                sp += 1;
                top = x[i as usize];
            }
            Op::Time => {
                stack[sp] = top;
                sp += 1;
                top = t;
            }
            Op::StateAddC(i, c) => {
                stack[sp] = top;
                sp += 1;
                top = x[i as usize] + c;
            }
            Op::StateMulC(i, c) => {
                stack[sp] = top;
                sp += 1;
                top = x[i as usize] * c;
            }
            Op::AddStateMulC(i, c) => top += x[i as usize] * c,
            Op::Arith(a) => {
                sp -= 1;
                top = a.apply(stack[sp], top);
            }
            Op::AddC(c) => top += c,
            Op::MulC(c) => top *= c,
            Op::DivC(c) => top /= c,
            Op::CSub(c) => top = -top + c,
            Op::CDiv(c) => top = S::from(c) / top,
            Op::ArithState(a, i) => top = a.apply(top, x[i as usize]),
            Op::Neg => top = -top,
            Op::Square => top = top * top,
            Op::Powi(n) => top = powi(top, n),
            Op::Powf(p) => top = top.powf(p),
            Op::F1(f) => top = apply1(f, top),
            Op::F2(f) => {
                sp -= 1;
                top = apply2(f, stack[sp], top);
            }
            Op::Store(i) => {
                out[i as usize] = top;
                sp = 0;
            }
        }
    }
    top
}
