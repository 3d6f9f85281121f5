//! A small expression language for systems, barriers, CLFs and features
//! given as text (scenario files, Python).
//!
//! A user-defined control-affine system (paper eq. "affine") states its drift
//! `f` and actuation `g` entry by entry as strings, e.g. `f = ["vx", "vy",
//! "0", "0"]`; barriers `b` (`"(px - cx)^2 + (py - cy)^2 - r^2"`), CLFs `V`,
//! reference controls, features `φ` and distances to the goal likewise. Each
//! string is compiled once by [`Expr::compile`] against a [`Scope`] (which
//! names are states, which is time, which are the scenario's parameters and
//! which stand for other compiled expressions) into a flat postfix program.
//! [`Expr::eval`] runs that program generic over the [`Scalar`], on `f64` and
//! on nested [`num_dual::Dual`] numbers alike, so that HOCBF rows
//! ([`crate::core::barrier`]), CLF rows and feature Jacobians come from
//! automatic differentiation exactly as for the built-in systems.
//!
//! Parameters ([`Binding::Value`]) are folded into the program at compile
//! time, together with every constant subexpression; an expression bound by
//! [`Binding::Expr`] (an obstacle centre `cx = "5 + 0.5*t"`) is substituted
//! inline, so a program needs only `x` and `t` at run time and its derivative
//! in `t` is exact. The grammar, the evaluation model and the kinks of
//! `abs`/`min`/`max`/`sign` are in `docs/method.md`, section "Expressions".
//!
//! ```
//! use feasible::core::expr::{Binding, Expr, Scope};
//! use num_dual::Dual64;
//!
//! let cx = Expr::compile("5 + 0.5*t", &Scope::new().time("t"), "obstacles.cx")?;
//! let scope = Scope::with_states(&["px", "py"])
//!     .time("t")
//!     .expr("cx", &cx)
//!     .value("cy", 1.0)
//!     .value("r", 2.0);
//! let b = Expr::compile("(px - cx)^2 + (py - cy)^2 - r^2", &scope, "barriers.disk.b")?;
//! assert_eq!(b.eval(&[6.0, 1.0], 0.0), 1.0 - 4.0);
//! // db/dt = -2 (px - cx) * 0.5 at px = 6, t = 0.
//! let dbdt = b.eval(&[Dual64::from(6.0), Dual64::from(1.0)], Dual64::new(0.0, 1.0));
//! assert_eq!(dbdt.eps, -1.0);
//! # Ok::<(), feasible::core::expr::ExprError>(())
//! ```

mod parse;
mod program;

use std::fmt;

use thiserror::Error;

use crate::core::system::Scalar;
use parse::{Ast, AstKind, BinOp, ParseError};
pub use program::MAX_STACK;
use program::{Arith, Callee, Func2, Kind, Node, Op};

/// Deepest nesting of parentheses, operators and calls [`Expr::compile`] accepts.
pub const MAX_NESTING: usize = parse::MAX_NESTING;

/// What a name in an expression stands for.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Binding<'a> {
    /// The state coordinate `x[i]`.
    State(usize),
    /// The time `t`.
    Time,
    /// A named parameter, folded into the program as a constant.
    Value(f64),
    /// A previously compiled expression, substituted inline (its states and
    /// time must mean the same here as where it was compiled).
    Expr(&'a Expr),
}

/// The names an expression may use. A later entry shadows an earlier one of
/// the same name; `pi` and `E` are known unless bound here.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scope<'a> {
    /// The names and what they stand for.
    pub names: Vec<(&'a str, Binding<'a>)>,
}

impl<'a> Scope<'a> {
    /// An empty scope.
    pub fn new() -> Self {
        Self::default()
    }

    /// States named `names[0]`, `names[1]`, ... in order.
    pub fn with_states(names: &[&'a str]) -> Self {
        Self {
            names: names
                .iter()
                .enumerate()
                .map(|(i, n)| (*n, Binding::State(i)))
                .collect(),
        }
    }

    /// Adds `name` with `binding`.
    pub fn bind(mut self, name: &'a str, binding: Binding<'a>) -> Self {
        self.names.push((name, binding));
        self
    }

    /// Adds `name` as state `x[index]`.
    pub fn state(self, name: &'a str, index: usize) -> Self {
        self.bind(name, Binding::State(index))
    }

    /// Adds `name` as the time.
    pub fn time(self, name: &'a str) -> Self {
        self.bind(name, Binding::Time)
    }

    /// Adds `name` as the constant `value`.
    pub fn value(self, name: &'a str, value: f64) -> Self {
        self.bind(name, Binding::Value(value))
    }

    /// Adds `name` as the expression `expr`, substituted inline.
    pub fn expr(self, name: &'a str, expr: &'a Expr) -> Self {
        self.bind(name, Binding::Expr(expr))
    }

    /// What `name` stands for: the last binding of that name.
    pub fn lookup(&self, name: &str) -> Option<Binding<'a>> {
        self.names
            .iter()
            .rev()
            .find(|(n, _)| *n == name)
            .map(|(_, b)| *b)
    }

    /// The bound names in order, each once.
    pub fn known_names(&self) -> Vec<&'a str> {
        let mut out: Vec<&'a str> = Vec::new();
        for (n, _) in &self.names {
            if !out.contains(n) {
                out.push(n);
            }
        }
        out
    }
}

/// Where an error is: the field, the 1-based column (in characters), the text.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Location {
    /// The field the text came from, e.g. `f[2]` or `barriers.disk.b`.
    pub field: String,
    /// 1-based column (in characters) of the offending token.
    pub column: usize,
    /// The whole text.
    pub text: String,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: column {} of `{}`",
            self.field, self.column, self.text
        )
    }
}

/// Why a text does not compile. Every message is one line naming the field,
/// the column and the text.
#[derive(Clone, Debug, PartialEq, Error)]
pub enum ExprError {
    /// Unexpected token, missing `)`, trailing input, empty expression.
    #[error("{at}: {message}")]
    Syntax {
        /// Where.
        at: Box<Location>,
        /// What is wrong.
        message: String,
    },
    /// A name the scope does not bind.
    #[error("{at}: unknown symbol `{name}`{} (known: {})", did_you_mean(.suggestion), list(.known))]
    UnknownSymbol {
        /// Where.
        at: Box<Location>,
        /// The unknown name.
        name: String,
        /// The names of the scope.
        known: Vec<String>,
        /// A known name (or function call) close to `name`.
        suggestion: Option<String>,
    },
    /// A call of a name that is no function.
    #[error("{at}: unknown function `{name}`{} (functions: {})", did_you_mean(.suggestion), program::FUNCTION_NAMES.join(", "))]
    UnknownFunction {
        /// Where.
        at: Box<Location>,
        /// The name called.
        name: String,
        /// A function close to `name`.
        suggestion: Option<String>,
    },
    /// A function called with the wrong number of arguments.
    #[error("{at}: `{function}` takes {expected} argument{}, found {found}", if *.expected == 1 { "" } else { "s" })]
    Arity {
        /// Where.
        at: Box<Location>,
        /// The function.
        function: String,
        /// Its number of arguments.
        expected: usize,
        /// The number given.
        found: usize,
    },
    /// Nesting beyond [`MAX_NESTING`] or a program needing more than [`MAX_STACK`] stack slots.
    #[error("{at}: expression too deep (more than {limit} {what})")]
    TooDeep {
        /// Where.
        at: Box<Location>,
        /// The limit exceeded.
        limit: usize,
        /// Which limit: nesting levels or stack slots.
        what: &'static str,
    },
    /// A literal, a parameter or a constant subexpression that is not finite.
    #[error("{at}: {what} `{source_text}` is {value}, not a finite number")]
    NonFinite {
        /// Where.
        at: Box<Location>,
        /// `literal`, `parameter` or `constant`.
        what: &'static str,
        /// The offending text.
        source_text: String,
        /// Its value.
        value: f64,
    },
}

impl ExprError {
    /// Where the error is.
    pub fn location(&self) -> &Location {
        match self {
            ExprError::Syntax { at, .. }
            | ExprError::UnknownSymbol { at, .. }
            | ExprError::UnknownFunction { at, .. }
            | ExprError::Arity { at, .. }
            | ExprError::TooDeep { at, .. }
            | ExprError::NonFinite { at, .. } => at,
        }
    }
}

fn did_you_mean(s: &Option<String>) -> String {
    s.as_ref()
        .map(|s| format!(", did you mean `{s}`?"))
        .unwrap_or_default()
}

fn list(names: &[String]) -> String {
    if names.is_empty() {
        "none".into()
    } else {
        names.join(", ")
    }
}

/// A compiled expression: a flat postfix program for a stack machine, with
/// its source text.
#[derive(Clone, Debug, PartialEq)]
pub struct Expr {
    ops: Vec<Op>,
    /// Stack slots the program needs (`1..=MAX_STACK`).
    depth: usize,
    text: String,
}

impl fmt::Display for Expr {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.text)
    }
}

impl Expr {
    /// Parses and compiles `text`; `field` (e.g. `"f[2]"`, `"barriers.disk.b"`) names it in errors.
    ///
    /// Never panics: every malformed input is an [`ExprError`].
    pub fn compile(text: &str, scope: &Scope<'_>, field: &str) -> Result<Expr, ExprError> {
        let chars: Vec<char> = text.chars().collect();
        let c = Compiler {
            scope,
            chars: &chars,
            field,
            text,
        };
        let ast = parse::parse(&chars).map_err(|e| c.parse_error(e))?;
        let node = c.lower(&ast)?;
        let mut ops = Vec::new();
        let depth = program::emit(&node, &mut ops).map_err(|col| ExprError::TooDeep {
            at: c.at(col),
            limit: MAX_STACK,
            what: "stack slots",
        })?;
        Ok(Expr {
            ops,
            depth,
            text: text.to_string(),
        })
    }

    /// Evaluates at states `x` and time `t`, generic over the scalar, without allocating.
    ///
    /// # Panics
    /// If `x` is shorter than [`Expr::min_states`] (a programming error of the caller).
    #[inline]
    pub fn eval<S: Scalar>(&self, x: &[S], t: S) -> S {
        // A constant or a bare state (most entries of `g`, many of `f`) needs no machine.
        match self.ops.as_slice() {
            [Op::Const(c)] => return S::from(*c),
            [Op::State(i)] => return x[*i as usize],
            _ => {}
        }
        match self.depth {
            0..=4 => program::run::<S, 4>(&self.ops, x, t, &mut []),
            5..=8 => program::run::<S, 8>(&self.ops, x, t, &mut []),
            9..=16 => program::run::<S, 16>(&self.ops, x, t, &mut []),
            _ => program::run::<S, MAX_STACK>(&self.ops, x, t, &mut []),
        }
    }

    /// `Some(v)` when the expression depends on no state and not on `t`.
    pub fn constant(&self) -> Option<f64> {
        match self.ops.as_slice() {
            [Op::Const(c)] => Some(*c),
            _ => None,
        }
    }

    /// The expression reads `x[i]`.
    pub fn uses_state(&self, i: usize) -> bool {
        self.states().any(|j| j == i)
    }

    /// The expression reads `t`.
    pub fn uses_time(&self) -> bool {
        self.ops.iter().any(|op| matches!(op, Op::Time))
    }

    /// `1 +` the largest state index read (0 when no state is read): the
    /// shortest `x` that [`Expr::eval`] accepts.
    pub fn min_states(&self) -> usize {
        self.states().map(|i| i + 1).max().unwrap_or(0)
    }

    /// The source text.
    pub fn text(&self) -> &str {
        &self.text
    }

    /// Instructions of the compiled program (a measure of its cost).
    pub fn len(&self) -> usize {
        self.ops.len()
    }

    /// Always `false`: a program computes one value.
    pub fn is_empty(&self) -> bool {
        self.ops.is_empty()
    }

    /// Stack slots the program needs.
    pub fn stack_depth(&self) -> usize {
        self.depth
    }

    fn states(&self) -> impl Iterator<Item = usize> + '_ {
        self.ops.iter().filter_map(|op| match op {
            Op::State(i)
            | Op::StateAddC(i, _)
            | Op::StateMulC(i, _)
            | Op::AddStateMulC(i, _)
            | Op::ArithState(_, i) => Some(*i as usize),
            _ => None,
        })
    }
}

/// Several expressions compiled into one program that writes `out[i]`: one
/// pass of the machine for a whole vector instead of one per entry.
///
/// [`ExprVector::affine_field`] builds `f(x) + g(x) u` this way, the `f64` hot
/// path of integration (each RK4 step evaluates it 16 times).
#[derive(Clone, Debug, PartialEq)]
pub struct ExprVector {
    ops: Vec<Op>,
    depth: usize,
    len: usize,
}

impl ExprVector {
    /// `f_i + Σ_j g_ij u_j` for `i < f.len()`, with `g` row-major (`m`
    /// columns) and the controls read as states `N + j` (`N = f.len()`).
    ///
    /// It rounds as `f_i` followed by `+= g_ij * u_j` in the order of `j`
    /// ([`crate::core::system::ControlAffine::vector_field`]): IEEE addition
    /// and multiplication commute exactly, and an entry of `g` that is the
    /// constant 0 is left out (it changes at most the sign of a zero).
    /// `None` when the shapes disagree or the sum exceeds [`MAX_STACK`].
    pub fn affine_field(f: &[Expr], g: &[Expr], m: usize) -> Option<ExprVector> {
        let n = f.len();
        if g.len() != n * m {
            return None;
        }
        let mut ops = Vec::new();
        let mut depth = 1;
        for (i, fi) in f.iter().enumerate() {
            let mut sum = program::to_node(&fi.ops, 0)?;
            for (j, gij) in g[i * m..(i + 1) * m].iter().enumerate() {
                if gij.constant() == Some(0.0) {
                    continue;
                }
                let u = Node {
                    kind: Kind::State(u32::try_from(n + j).ok()?),
                    col: 0,
                };
                let term = Node {
                    kind: Kind::Arith(
                        Arith::Mul,
                        Box::new(program::to_node(&gij.ops, 0)?),
                        Box::new(u),
                    ),
                    col: 0,
                };
                sum = Node {
                    kind: Kind::Arith(Arith::Add, Box::new(sum), Box::new(term)),
                    col: 0,
                };
            }
            depth = depth.max(program::emit(&sum, &mut ops).ok()?);
            ops.push(Op::Store(u32::try_from(i).ok()?));
        }
        Some(ExprVector { ops, depth, len: n })
    }

    /// Number of outputs.
    pub fn len(&self) -> usize {
        self.len
    }

    /// No outputs.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Evaluates every output at inputs `x` and time `t` into `out`, without allocating.
    ///
    /// # Panics
    /// If `x` is shorter than the inputs read or `out` than [`ExprVector::len`]
    /// (programming errors of the caller).
    #[inline]
    pub fn eval_into<S: Scalar>(&self, x: &[S], t: S, out: &mut [S]) {
        assert!(
            out.len() >= self.len,
            "ExprVector::eval_into: out too short"
        );
        match self.depth {
            0..=4 => program::run::<S, 4>(&self.ops, x, t, out),
            5..=8 => program::run::<S, 8>(&self.ops, x, t, out),
            9..=16 => program::run::<S, 16>(&self.ops, x, t, out),
            _ => program::run::<S, MAX_STACK>(&self.ops, x, t, out),
        };
    }
}

/// Resolves names and folds constants: [`Ast`] → [`Node`].
struct Compiler<'c, 'a> {
    scope: &'c Scope<'a>,
    chars: &'c [char],
    field: &'c str,
    text: &'c str,
}

impl Compiler<'_, '_> {
    /// The location of 0-based character `col`.
    fn at(&self, col: usize) -> Box<Location> {
        Box::new(Location {
            field: self.field.to_string(),
            column: col + 1,
            text: self.text.to_string(),
        })
    }

    fn span(&self, ast: &Ast) -> String {
        let end = ast.end.min(self.chars.len());
        self.chars[ast.start.min(end)..end].iter().collect()
    }

    fn parse_error(&self, e: ParseError) -> ExprError {
        match e {
            ParseError::Syntax { at, message } => ExprError::Syntax {
                at: self.at(at),
                message,
            },
            ParseError::NonFiniteLiteral { at, literal } => ExprError::NonFinite {
                at: self.at(at),
                what: "literal",
                source_text: literal,
                value: f64::INFINITY,
            },
            ParseError::TooDeep { at } => ExprError::TooDeep {
                at: self.at(at),
                limit: MAX_NESTING,
                what: "nesting levels",
            },
        }
    }

    fn node(kind: Kind, col: usize) -> Node {
        Node { kind, col }
    }

    /// Folds `node` to a constant when its operands are constants, running
    /// the same program the machine would run; a non-finite result is an error.
    fn fold(&self, node: Node, ast: &Ast) -> Result<Node, ExprError> {
        let all_const = match &node.kind {
            Kind::Const(_) | Kind::State(_) | Kind::Time => return Ok(node),
            Kind::Neg(a) | Kind::Powi(a, _) | Kind::Powf(a, _) | Kind::F1(_, a) => {
                a.constant().is_some()
            }
            Kind::Arith(_, a, b) | Kind::F2(_, a, b) => {
                a.constant().is_some() && b.constant().is_some()
            }
        };
        if !all_const {
            return Ok(node);
        }
        let mut ops = Vec::new();
        // Depth 2 at most: both operands are constants.
        let _ = program::emit(&node, &mut ops);
        let value = program::run::<f64, 4>(&ops, &[], 0.0, &mut []);
        if !value.is_finite() {
            return Err(ExprError::NonFinite {
                at: self.at(ast.start),
                what: "constant",
                source_text: self.span(ast),
                value,
            });
        }
        Ok(Self::node(Kind::Const(value), node.col))
    }

    fn lower(&self, ast: &Ast) -> Result<Node, ExprError> {
        let col = ast.start;
        let node = match &ast.kind {
            AstKind::Num(v) => Self::node(Kind::Const(*v), col),
            AstKind::Name(name) => return self.name(name, ast),
            AstKind::Neg(a) => {
                let a = self.lower(a)?;
                match a.kind {
                    Kind::Neg(inner) => return Ok(*inner),
                    kind => Self::node(Kind::Neg(Box::new(Node { kind, col: a.col })), col),
                }
            }
            AstKind::Bin(op, a, b) => {
                let (la, lb) = (self.lower(a)?, self.lower(b)?);
                let arith = match op {
                    BinOp::Add => Arith::Add,
                    BinOp::Sub => Arith::Sub,
                    BinOp::Mul => Arith::Mul,
                    BinOp::Div => Arith::Div,
                    BinOp::Pow => return self.fold(Self::power(la, lb, col), ast),
                };
                Self::node(Kind::Arith(arith, Box::new(la), Box::new(lb)), col)
            }
            AstKind::Call(name, args) => return self.call(name, args, ast),
        };
        self.fold(node, ast)
    }

    /// `a^b`: `powi` for an integer constant `b`, `powf` for another constant, else `exp(b ln a)`.
    fn power(a: Node, b: Node, col: usize) -> Node {
        match b.constant() {
            Some(1.0) => a,
            Some(p) if p.fract() == 0.0 && p.abs() <= f64::from(i32::MAX) => {
                Self::node(Kind::Powi(Box::new(a), p as i32), col)
            }
            Some(p) => Self::node(Kind::Powf(Box::new(a), p), col),
            None => Self::node(Kind::F2(Func2::Pow, Box::new(a), Box::new(b)), col),
        }
    }

    fn name(&self, name: &str, ast: &Ast) -> Result<Node, ExprError> {
        let col = ast.start;
        match self.scope.lookup(name) {
            Some(Binding::State(i)) => {
                // An index beyond u32 cannot address a slice of states in practice;
                // it maps to u32::MAX, which `eval` rejects like any short `x`.
                let i = u32::try_from(i).unwrap_or(u32::MAX);
                Ok(Self::node(Kind::State(i), col))
            }
            Some(Binding::Time) => Ok(Self::node(Kind::Time, col)),
            Some(Binding::Value(v)) if v.is_finite() => Ok(Self::node(Kind::Const(v), col)),
            Some(Binding::Value(v)) => Err(ExprError::NonFinite {
                at: self.at(col),
                what: "parameter",
                source_text: name.to_string(),
                value: v,
            }),
            Some(Binding::Expr(e)) => {
                program::to_node(&e.ops, col).ok_or_else(|| ExprError::Syntax {
                    at: self.at(col),
                    message: format!("`{name}` is bound to a malformed program"),
                })
            }
            None => match name {
                "pi" => Ok(Self::node(Kind::Const(std::f64::consts::PI), col)),
                "E" => Ok(Self::node(Kind::Const(std::f64::consts::E), col)),
                _ if program::lookup_function(name).is_some() => Err(ExprError::Syntax {
                    at: self.at(col),
                    message: format!("`{name}` is a function: call it as `{name}(...)`"),
                }),
                _ => {
                    let known: Vec<String> = self
                        .scope
                        .known_names()
                        .into_iter()
                        .map(String::from)
                        .collect();
                    let mut candidates: Vec<String> = known.clone();
                    candidates.extend(["pi".to_string(), "E".to_string()]);
                    candidates.extend(program::FUNCTION_NAMES.iter().map(|f| format!("{f}(...)")));
                    Err(ExprError::UnknownSymbol {
                        at: self.at(col),
                        name: name.to_string(),
                        suggestion: closest(name, &candidates),
                        known,
                    })
                }
            },
        }
    }

    fn call(&self, name: &str, args: &[Ast], ast: &Ast) -> Result<Node, ExprError> {
        let col = ast.start;
        let Some(callee) = program::lookup_function(name) else {
            let functions: Vec<String> = program::FUNCTION_NAMES
                .iter()
                .map(|s| s.to_string())
                .collect();
            return Err(ExprError::UnknownFunction {
                at: self.at(col),
                name: name.to_string(),
                suggestion: closest(name, &functions),
            });
        };
        let expected = match callee {
            Callee::One(_) => 1,
            Callee::Two(_) | Callee::Power => 2,
        };
        if args.len() != expected {
            return Err(ExprError::Arity {
                at: self.at(col),
                function: name.to_string(),
                expected,
                found: args.len(),
            });
        }
        let mut lowered = args
            .iter()
            .map(|a| self.lower(a))
            .collect::<Result<Vec<_>, _>>()?;
        let node = match callee {
            Callee::One(f) => {
                let a = lowered.pop().map(Box::new);
                match a {
                    Some(a) => Self::node(Kind::F1(f, a), col),
                    None => unreachable_arity(col),
                }
            }
            Callee::Two(_) | Callee::Power => {
                let (Some(b), Some(a)) = (lowered.pop(), lowered.pop()) else {
                    return Ok(unreachable_arity(col));
                };
                match callee {
                    Callee::Two(f) => Self::node(Kind::F2(f, Box::new(a), Box::new(b)), col),
                    _ => Self::power(a, b, col),
                }
            }
        };
        self.fold(node, ast)
    }
}

/// Never reached (the arity was checked); a NaN constant rather than a panic.
fn unreachable_arity(col: usize) -> Node {
    Node {
        kind: Kind::Const(f64::NAN),
        col,
    }
}

/// The candidate closest to `name` by edit distance (case-insensitive), if close.
fn closest(name: &str, candidates: &[String]) -> Option<String> {
    let lower = name.to_lowercase();
    let limit = if name.chars().count() <= 3 { 1 } else { 2 };
    candidates
        .iter()
        .map(|c| {
            let bare = c.trim_end_matches("(...)").to_lowercase();
            (levenshtein(&lower, &bare), c)
        })
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c.clone())
}

fn levenshtein(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != *cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

#[cfg(test)]
mod tests;
