//! Expressions by precedence — OR XOR, AND, comparisons, + -, * / DIV MOD, unary — over
//! postfix component access and primaries: literals, parentheses, aggregates, identifiers
//! and function calls. Each level of nesting counts against the depth bound.

use super::{is_kw, Parser};
use crate::rapid::ast::*;
use crate::rapid::lexer::Tok;
use crate::rapid::SyntaxError;

impl Parser {
    pub(super) fn expr(&mut self) -> Result<Expr, SyntaxError> {
        self.enter()?;
        let e = self.binary(0);
        self.leave();
        e
    }

    /// OR XOR < AND < comparisons < + - < * / DIV MOD < unary.
    fn binary(&mut self, level: usize) -> Result<Expr, SyntaxError> {
        if level == 3 {
            return self.additive();
        }
        let mut lhs = self.binary(level + 1)?;
        loop {
            let pos = self.peek().pos;
            let tok = &self.peek().tok;
            let op = match level {
                0 if is_kw(tok, "OR") => BinOp::Or,
                0 if is_kw(tok, "XOR") => BinOp::Xor,
                1 if is_kw(tok, "AND") => BinOp::And,
                2 => match tok {
                    Tok::Eq => BinOp::Eq,
                    Tok::Ne => BinOp::Ne,
                    Tok::Lt => BinOp::Lt,
                    Tok::Gt => BinOp::Gt,
                    Tok::Le => BinOp::Le,
                    Tok::Ge => BinOp::Ge,
                    _ => break,
                },
                _ => break,
            };
            self.bump();
            let rhs = self.binary(level + 1)?;
            lhs = Expr {
                kind: ExprKind::Binary(op, Box::new(lhs), Box::new(rhs)),
                pos,
            };
        }
        Ok(lhs)
    }

    fn additive(&mut self) -> Result<Expr, SyntaxError> {
        let mut lhs = self.term()?;
        loop {
            let pos = self.peek().pos;
            let op = match self.peek().tok {
                Tok::Plus => BinOp::Add,
                Tok::Minus => BinOp::Sub,
                _ => break,
            };
            self.bump();
            let rhs = self.term()?;
            lhs = Expr {
                kind: ExprKind::Binary(op, Box::new(lhs), Box::new(rhs)),
                pos,
            };
        }
        Ok(lhs)
    }

    /// A product of unaries.
    fn term(&mut self) -> Result<Expr, SyntaxError> {
        let mut lhs = self.unary()?;
        loop {
            let pos = self.peek().pos;
            let tok = &self.peek().tok;
            let op = match tok {
                Tok::Star => BinOp::Mul,
                Tok::Slash => BinOp::Div,
                t if is_kw(t, "DIV") => BinOp::IntDiv,
                t if is_kw(t, "MOD") => BinOp::Mod,
                _ => break,
            };
            self.bump();
            let rhs = self.unary()?;
            lhs = Expr {
                kind: ExprKind::Binary(op, Box::new(lhs), Box::new(rhs)),
                pos,
            };
        }
        Ok(lhs)
    }

    fn unary(&mut self) -> Result<Expr, SyntaxError> {
        self.enter()?;
        let pos = self.peek().pos;
        let e = if self.eat(&Tok::Minus) {
            let e = self.unary()?;
            Expr {
                kind: ExprKind::Unary(UnOp::Neg, Box::new(e)),
                pos,
            }
        } else if self.eat(&Tok::Plus) {
            self.unary()?
        } else if self.eat_kw("NOT") {
            let e = self.unary()?;
            Expr {
                kind: ExprKind::Unary(UnOp::Not, Box::new(e)),
                pos,
            }
        } else {
            self.postfix()?
        };
        self.leave();
        Ok(e)
    }

    fn postfix(&mut self) -> Result<Expr, SyntaxError> {
        let mut e = self.primary()?;
        while self.peek().tok == Tok::Dot {
            let pos = self.peek().pos;
            self.bump();
            let field = self.ident("a component name")?;
            e = Expr {
                kind: ExprKind::Field(Box::new(e), field),
                pos,
            };
        }
        Ok(e)
    }

    fn primary(&mut self) -> Result<Expr, SyntaxError> {
        let pos = self.peek().pos;
        let kind = match self.peek().tok.clone() {
            Tok::Num(v) => {
                self.bump();
                ExprKind::Num(v)
            }
            Tok::Str(s) => {
                self.bump();
                ExprKind::Str(s)
            }
            Tok::LParen => {
                self.bump();
                let e = self.expr()?;
                self.expect(Tok::RParen)?;
                return Ok(e);
            }
            Tok::LBracket => {
                self.bump();
                let mut items = Vec::new();
                if !self.eat(&Tok::RBracket) {
                    loop {
                        items.push(self.expr()?);
                        if self.eat(&Tok::RBracket) {
                            break;
                        }
                        if !self.eat(&Tok::Comma) {
                            return self.unexpected("',' or ']'");
                        }
                    }
                }
                ExprKind::Agg(items)
            }
            Tok::Ident(s) if s.eq_ignore_ascii_case("TRUE") => {
                self.bump();
                ExprKind::Bool(true)
            }
            Tok::Ident(s) if s.eq_ignore_ascii_case("FALSE") => {
                self.bump();
                ExprKind::Bool(false)
            }
            Tok::Ident(_) => {
                let name = self.ident("a value")?;
                if *self.peek_at(0) == Tok::LParen {
                    self.bump();
                    let mut args = Vec::new();
                    if !self.eat(&Tok::RParen) {
                        loop {
                            if self.peek().tok == Tok::Backslash {
                                args.push(self.optional_arg()?);
                            } else {
                                let apos = self.peek().pos;
                                let value = self.expr()?;
                                args.push(Arg {
                                    name: None,
                                    value: Some(value),
                                    pos: apos,
                                });
                            }
                            while self.peek().tok == Tok::Backslash {
                                args.push(self.optional_arg()?);
                            }
                            if self.eat(&Tok::RParen) {
                                break;
                            }
                            if !self.eat(&Tok::Comma) {
                                return self.unexpected("',' or ')'");
                            }
                        }
                    }
                    ExprKind::Call { name, args }
                } else {
                    ExprKind::Ident(name)
                }
            }
            _ => return self.unexpected("a value"),
        };
        Ok(Expr { kind, pos })
    }
}
