//! Recursive-descent parser for the RAPID the sim understands: one `MODULE` with data
//! declarations and `PROC`s (locals, an optional `ERROR` clause), the statements IF /
//! ELSEIF / ELSE, FOR, WHILE, RETURN, EXIT, RAISE, assignments, procedure calls with
//! optional arguments and switches, and late-bound calls `%"name"%`. Nesting is bounded so
//! no input can exhaust the stack.
//!
//! This file holds the token cursor (peek, eat, expect, identifiers, the depth bound);
//! `decl` the module, data declarations and PROCs, `stmt` statement lists and call
//! arguments, `expr` expressions by precedence.

mod decl;
mod expr;
mod stmt;

use super::ast::*;
use super::lexer::{lex, Tok, Token};
use super::SyntaxError;

/// Deepest nesting of expressions and blocks accepted.
const MAX_DEPTH: usize = 64;

pub fn parse_module(src: &str) -> Result<Module, SyntaxError> {
    let tokens = lex(src)?;
    let mut p = Parser {
        t: tokens,
        i: 0,
        depth: 0,
    };
    p.module()
}

struct Parser {
    t: Vec<Token>,
    i: usize,
    depth: usize,
}

fn is_kw(tok: &Tok, kw: &str) -> bool {
    matches!(tok, Tok::Ident(s) if s.eq_ignore_ascii_case(kw))
}

impl Parser {
    fn peek(&self) -> &Token {
        &self.t[self.i]
    }

    fn peek_at(&self, k: usize) -> &Tok {
        &self.t[(self.i + k).min(self.t.len() - 1)].tok
    }

    fn bump(&mut self) -> Token {
        let t = self.t[self.i].clone();
        if self.i + 1 < self.t.len() {
            self.i += 1;
        }
        t
    }

    fn err<T>(&self, msg: impl Into<String>) -> Result<T, SyntaxError> {
        Err(SyntaxError {
            pos: self.peek().pos,
            msg: msg.into(),
        })
    }

    fn unexpected<T>(&self, wanted: &str) -> Result<T, SyntaxError> {
        self.err(format!(
            "expected {wanted}, found {}",
            self.peek().tok.describe()
        ))
    }

    fn at_kw(&self, kw: &str) -> bool {
        is_kw(&self.peek().tok, kw)
    }

    fn eat_kw(&mut self, kw: &str) -> bool {
        if self.at_kw(kw) {
            self.bump();
            true
        } else {
            false
        }
    }

    fn expect_kw(&mut self, kw: &str) -> Result<(), SyntaxError> {
        if self.eat_kw(kw) {
            Ok(())
        } else {
            self.unexpected(kw)
        }
    }

    fn eat(&mut self, tok: &Tok) -> bool {
        if &self.peek().tok == tok {
            self.bump();
            true
        } else {
            false
        }
    }

    fn expect(&mut self, tok: Tok) -> Result<(), SyntaxError> {
        if self.eat(&tok) {
            Ok(())
        } else {
            self.unexpected(&tok.describe())
        }
    }

    /// An identifier that is not a reserved word.
    fn ident(&mut self, what: &str) -> Result<String, SyntaxError> {
        match &self.peek().tok {
            Tok::Ident(s)
                if !super::emit::RESERVED
                    .iter()
                    .any(|r| r.eq_ignore_ascii_case(s)) =>
            {
                if s.len() > super::emit::MAX_IDENT_LEN {
                    return self.err(format!(
                        "identifier {s:?} is longer than {} characters",
                        super::emit::MAX_IDENT_LEN
                    ));
                }
                let s = s.clone();
                self.bump();
                Ok(s)
            }
            _ => self.unexpected(what),
        }
    }

    fn enter(&mut self) -> Result<(), SyntaxError> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            return self.err(format!("nesting deeper than {MAX_DEPTH}"));
        }
        Ok(())
    }

    fn leave(&mut self) {
        self.depth -= 1;
    }
}
