//! Lexer and Pratt parser: text → [`Ast`] with 0-based character spans.
//!
//! Grammar (lowest to highest precedence; `^` and `**` are the same operator):
//!
//! ```text
//! expr    := sum
//! sum     := product (("+" | "-") product)*            left-associative
//! product := unary (("*" | "/") unary)*                left-associative
//! unary   := ("-" | "+") unary | power
//! power   := atom (("^" | "**") unary)?                right-associative
//! atom    := number | name | name "(" args? ")" | "(" expr ")"
//! args    := expr ("," expr)*
//! number  := digits ["." digits*] [exp] | "." digits [exp];  exp := ("e" | "E") ["+" | "-"] digits
//! name    := [A-Za-z_][A-Za-z0-9_]*
//! ```
//!
//! So `-x^2 = -(x^2)`, `2^3^2 = 2^(3^2)` and `2^-x = 2^(-x)`, as in Python.

/// Deepest nesting of the syntax tree the parser accepts (bounds the
/// recursion of the parser and of the compiler on adversarial input).
pub(crate) const MAX_NESTING: usize = 200;

/// A binary operator.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum BinOp {
    Add,
    Sub,
    Mul,
    Div,
    Pow,
}

/// A syntax tree node with its character span `[start, end)` in the text.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Ast {
    pub kind: AstKind,
    pub start: usize,
    pub end: usize,
    /// Height of the tree below this node (a leaf has 1).
    pub height: usize,
}

/// The kinds of syntax tree nodes.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum AstKind {
    Num(f64),
    Name(String),
    Neg(Box<Ast>),
    Bin(BinOp, Box<Ast>, Box<Ast>),
    /// A call: the name's span is `[start, start + name.len())`.
    Call(String, Vec<Ast>),
}

/// A parse failure: what went wrong and at which character (0-based).
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum ParseError {
    /// A syntax error with its message.
    Syntax { at: usize, message: String },
    /// A number literal that is not finite (`1e999`).
    NonFiniteLiteral { at: usize, literal: String },
    /// Nesting beyond [`MAX_NESTING`].
    TooDeep { at: usize },
}

#[derive(Clone, Debug, PartialEq)]
enum Tok {
    Num(f64, String),
    Name(String),
    Plus,
    Minus,
    Star,
    Slash,
    Pow,
    LParen,
    RParen,
    Comma,
    End,
}

impl Tok {
    fn describe(&self) -> String {
        match self {
            Tok::Num(_, s) => format!("number `{s}`"),
            Tok::Name(n) => format!("name `{n}`"),
            Tok::Plus => "`+`".into(),
            Tok::Minus => "`-`".into(),
            Tok::Star => "`*`".into(),
            Tok::Slash => "`/`".into(),
            Tok::Pow => "`^`".into(),
            Tok::LParen => "`(`".into(),
            Tok::RParen => "`)`".into(),
            Tok::Comma => "`,`".into(),
            Tok::End => "end of input".into(),
        }
    }
}

/// Splits `chars` into tokens with their start positions; the last is [`Tok::End`].
fn lex(chars: &[char]) -> Result<Vec<(Tok, usize)>, ParseError> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let start = i;
        if c.is_whitespace() {
            i += 1;
            continue;
        }
        if c.is_ascii_digit() || (c == '.' && chars.get(i + 1).is_some_and(char::is_ascii_digit)) {
            while i < chars.len() && chars[i].is_ascii_digit() {
                i += 1;
            }
            if i < chars.len() && chars[i] == '.' {
                i += 1;
                while i < chars.len() && chars[i].is_ascii_digit() {
                    i += 1;
                }
            }
            if i < chars.len() && (chars[i] == 'e' || chars[i] == 'E') {
                let mut j = i + 1;
                if j < chars.len() && (chars[j] == '+' || chars[j] == '-') {
                    j += 1;
                }
                if j < chars.len() && chars[j].is_ascii_digit() {
                    while j < chars.len() && chars[j].is_ascii_digit() {
                        j += 1;
                    }
                    i = j;
                } else {
                    return Err(ParseError::Syntax {
                        at: start,
                        message: format!(
                            "malformed number `{}` (an exponent needs digits)",
                            chars[start..j.min(chars.len())].iter().collect::<String>()
                        ),
                    });
                }
            }
            let literal: String = chars[start..i].iter().collect();
            let value = literal.parse::<f64>().map_err(|_| ParseError::Syntax {
                at: start,
                message: format!("malformed number `{literal}`"),
            })?;
            if !value.is_finite() {
                return Err(ParseError::NonFiniteLiteral { at: start, literal });
            }
            out.push((Tok::Num(value, literal), start));
            continue;
        }
        if c.is_ascii_alphabetic() || c == '_' {
            while i < chars.len() && (chars[i].is_ascii_alphanumeric() || chars[i] == '_') {
                i += 1;
            }
            out.push((Tok::Name(chars[start..i].iter().collect()), start));
            continue;
        }
        let tok = match c {
            '+' => Tok::Plus,
            '-' => Tok::Minus,
            '*' if chars.get(i + 1) == Some(&'*') => {
                i += 1;
                Tok::Pow
            }
            '*' => Tok::Star,
            '/' => Tok::Slash,
            '^' => Tok::Pow,
            '(' => Tok::LParen,
            ')' => Tok::RParen,
            ',' => Tok::Comma,
            other => {
                return Err(ParseError::Syntax {
                    at: start,
                    message: format!("unexpected character `{other}`"),
                });
            }
        };
        i += 1;
        out.push((tok, start));
    }
    out.push((Tok::End, chars.len()));
    Ok(out)
}

/// Binding powers: `(left, right)` of the infix operators.
fn infix_power(tok: &Tok) -> Option<(u8, u8, BinOp)> {
    Some(match tok {
        Tok::Plus => (1, 2, BinOp::Add),
        Tok::Minus => (1, 2, BinOp::Sub),
        Tok::Star => (3, 4, BinOp::Mul),
        Tok::Slash => (3, 4, BinOp::Div),
        // Right-associative; its right operand may start with a unary sign.
        Tok::Pow => (7, 6, BinOp::Pow),
        _ => return None,
    })
}

/// Right binding power of unary `-`/`+`: above `*`, below `^`.
const UNARY_POWER: u8 = 5;

struct Parser {
    toks: Vec<(Tok, usize)>,
    pos: usize,
    /// Current recursion depth.
    depth: usize,
}

impl Parser {
    fn peek(&self) -> &(Tok, usize) {
        // The token list always ends with `End`, which is never consumed past.
        &self.toks[self.pos.min(self.toks.len() - 1)]
    }

    fn bump(&mut self) -> (Tok, usize) {
        let t = self.peek().clone();
        if self.pos < self.toks.len() - 1 {
            self.pos += 1;
        }
        t
    }

    fn enter(&mut self, at: usize) -> Result<(), ParseError> {
        self.depth += 1;
        if self.depth > MAX_NESTING {
            return Err(ParseError::TooDeep { at });
        }
        Ok(())
    }

    fn node(kind: AstKind, start: usize, end: usize, height: usize) -> Result<Ast, ParseError> {
        if height > MAX_NESTING {
            return Err(ParseError::TooDeep { at: start });
        }
        Ok(Ast {
            kind,
            start,
            end,
            height,
        })
    }

    fn expr(&mut self, min_power: u8) -> Result<Ast, ParseError> {
        let at = self.peek().1;
        self.enter(at)?;
        let mut lhs = self.prefix()?;
        while let Some((left, right, op)) = infix_power(&self.peek().0) {
            if left < min_power {
                break;
            }
            self.bump();
            let rhs = self.expr(right)?;
            let (start, end) = (lhs.start, rhs.end);
            let height = lhs.height.max(rhs.height) + 1;
            lhs = Self::node(
                AstKind::Bin(op, Box::new(lhs), Box::new(rhs)),
                start,
                end,
                height,
            )?;
        }
        self.depth -= 1;
        Ok(lhs)
    }

    fn prefix(&mut self) -> Result<Ast, ParseError> {
        let (tok, at) = self.bump();
        match tok {
            Tok::Num(v, s) => Self::node(AstKind::Num(v), at, at + s.chars().count(), 1),
            Tok::Name(name) => {
                let end = at + name.len();
                if self.peek().0 != Tok::LParen {
                    return Self::node(AstKind::Name(name), at, end, 1);
                }
                let open = self.bump().1;
                let mut args = Vec::new();
                if self.peek().0 == Tok::RParen {
                    let close = self.bump().1;
                    return Self::node(AstKind::Call(name, args), at, close + 1, 1);
                }
                loop {
                    args.push(self.expr(0)?);
                    let (t, p) = self.bump();
                    match t {
                        Tok::Comma => continue,
                        Tok::RParen => {
                            let height = args.iter().map(|a| a.height).max().unwrap_or(0) + 1;
                            return Self::node(AstKind::Call(name, args), at, p + 1, height);
                        }
                        other => {
                            return Err(ParseError::Syntax {
                                at: p,
                                message: format!(
                                    "expected `,` or `)` closing the call of `{name}` opened at column {}, found {}",
                                    open + 1,
                                    other.describe()
                                ),
                            });
                        }
                    }
                }
            }
            Tok::LParen => {
                let inner = self.expr(0)?;
                let (t, p) = self.bump();
                if t != Tok::RParen {
                    return Err(ParseError::Syntax {
                        at: p,
                        message: format!(
                            "missing `)` for the `(` at column {}, found {}",
                            at + 1,
                            t.describe()
                        ),
                    });
                }
                // Parentheses only group: keep the inner node with the wider span.
                Ok(Ast {
                    start: at,
                    end: p + 1,
                    ..inner
                })
            }
            Tok::Minus | Tok::Plus => {
                self.enter(at)?;
                let operand = self.expr(UNARY_POWER)?;
                self.depth -= 1;
                if tok == Tok::Plus {
                    return Ok(Ast {
                        start: at,
                        ..operand
                    });
                }
                let (end, height) = (operand.end, operand.height + 1);
                Self::node(AstKind::Neg(Box::new(operand)), at, end, height)
            }
            other => Err(ParseError::Syntax {
                at,
                message: format!(
                    "expected a number, a name or `(`, found {}",
                    other.describe()
                ),
            }),
        }
    }
}

/// Parses `chars` (the text as characters) into a syntax tree.
pub(crate) fn parse(chars: &[char]) -> Result<Ast, ParseError> {
    let toks = lex(chars)?;
    if toks.len() == 1 {
        return Err(ParseError::Syntax {
            at: 0,
            message: "empty expression".into(),
        });
    }
    let mut p = Parser {
        toks,
        pos: 0,
        depth: 0,
    };
    let ast = p.expr(0)?;
    let (t, at) = p.peek().clone();
    if t != Tok::End {
        let rest: String = chars[at..].iter().collect();
        let hint = match t {
            Tok::RParen => "unmatched `)`".to_string(),
            Tok::Num(..) | Tok::Name(_) | Tok::LParen => format!(
                "unexpected {} after a complete operand (implicit multiplication is not supported: write `*`)",
                t.describe()
            ),
            _ => format!("unexpected {}", t.describe()),
        };
        return Err(ParseError::Syntax {
            at,
            message: format!("{hint}; trailing input `{}`", rest.trim_end()),
        });
    }
    Ok(ast)
}
