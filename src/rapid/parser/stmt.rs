//! Statements: blocks up to their closing word, IF / ELSEIF / ELSE and the compact IF,
//! FOR, WHILE, RETURN, EXIT, RAISE, late-bound calls `%"name"%`, assignments to a
//! variable or a component, and procedure calls with their optional arguments and switches.

use super::Parser;
use crate::rapid::ast::*;
use crate::rapid::lexer::Tok;
use crate::rapid::SyntaxError;

/// Words that end a statement list.
const BLOCK_END: &[&str] = &[
    "ENDPROC",
    "ENDIF",
    "ELSE",
    "ELSEIF",
    "ENDFOR",
    "ENDWHILE",
    "ERROR",
    "ENDMODULE",
];

impl Parser {
    pub(super) fn block(&mut self) -> Result<Vec<Stmt>, SyntaxError> {
        self.enter()?;
        let mut out = Vec::new();
        while !BLOCK_END.iter().any(|k| self.at_kw(k)) {
            if self.peek().tok == Tok::Eof {
                return self.unexpected("a statement or the end of the block");
            }
            out.push(self.stmt()?);
        }
        self.leave();
        Ok(out)
    }

    fn stmt(&mut self) -> Result<Stmt, SyntaxError> {
        let pos = self.peek().pos;
        let kind = if self.eat_kw("IF") {
            let cond = self.expr()?;
            if self.eat_kw("THEN") {
                let mut branches = vec![(cond, self.block()?)];
                let mut otherwise = None;
                loop {
                    if self.eat_kw("ELSEIF") {
                        let c = self.expr()?;
                        self.expect_kw("THEN")?;
                        branches.push((c, self.block()?));
                    } else if self.eat_kw("ELSE") {
                        otherwise = Some(self.block()?);
                        self.expect_kw("ENDIF")?;
                        break;
                    } else {
                        self.expect_kw("ENDIF")?;
                        break;
                    }
                }
                StmtKind::If {
                    branches,
                    otherwise,
                }
            } else {
                // The compact IF: one statement, no THEN.
                self.enter()?;
                let s = self.stmt()?;
                self.leave();
                StmtKind::If {
                    branches: vec![(cond, vec![s])],
                    otherwise: None,
                }
            }
        } else if self.eat_kw("FOR") {
            let var = self.ident("a loop variable")?;
            self.expect_kw("FROM")?;
            let from = self.expr()?;
            self.expect_kw("TO")?;
            let to = self.expr()?;
            let step = if self.eat_kw("STEP") {
                Some(self.expr()?)
            } else {
                None
            };
            self.expect_kw("DO")?;
            let body = self.block()?;
            self.expect_kw("ENDFOR")?;
            StmtKind::For {
                var,
                from,
                to,
                step,
                body,
            }
        } else if self.eat_kw("WHILE") {
            let cond = self.expr()?;
            self.expect_kw("DO")?;
            let body = self.block()?;
            self.expect_kw("ENDWHILE")?;
            StmtKind::While { cond, body }
        } else if self.eat_kw("RETURN") {
            self.expect(Tok::Semi)?;
            return Ok(Stmt {
                kind: StmtKind::Return,
                pos,
            });
        } else if self.eat_kw("EXIT") {
            self.expect(Tok::Semi)?;
            return Ok(Stmt {
                kind: StmtKind::Exit,
                pos,
            });
        } else if self.eat_kw("RAISE") {
            self.expect(Tok::Semi)?;
            return Ok(Stmt {
                kind: StmtKind::Raise,
                pos,
            });
        } else if self.at_kw("RETRY") || self.at_kw("TRYNEXT") {
            return self.err(format!(
                "{} is not supported by the virtual controller",
                self.peek().tok.describe()
            ));
        } else if self.eat(&Tok::Percent) {
            let proc = self.expr()?;
            self.expect(Tok::Percent)?;
            let args = self.args()?;
            StmtKind::LateCall { proc, args }
        } else {
            let name = self.ident("a statement")?;
            match self.peek().tok {
                Tok::Assign | Tok::Dot => {
                    let mut path = Vec::new();
                    while self.eat(&Tok::Dot) {
                        path.push(self.ident("a component name")?);
                    }
                    self.expect(Tok::Assign)?;
                    let value = self.expr()?;
                    self.expect(Tok::Semi)?;
                    return Ok(Stmt {
                        kind: StmtKind::Assign {
                            target: name,
                            path,
                            value,
                        },
                        pos,
                    });
                }
                _ => {
                    let args = self.args()?;
                    StmtKind::Call { name, args }
                }
            }
        };
        Ok(Stmt { kind, pos })
    }

    /// Arguments of a procedure call up to and including the `;`.
    fn args(&mut self) -> Result<Vec<Arg>, SyntaxError> {
        let mut args = Vec::new();
        if self.eat(&Tok::Semi) {
            return Ok(args);
        }
        loop {
            if self.peek().tok == Tok::Backslash {
                args.push(self.optional_arg()?);
            } else {
                let pos = self.peek().pos;
                let value = self.expr()?;
                args.push(Arg {
                    name: None,
                    value: Some(value),
                    pos,
                });
            }
            // Optional arguments may follow without a comma.
            while self.peek().tok == Tok::Backslash {
                args.push(self.optional_arg()?);
            }
            if self.eat(&Tok::Semi) {
                return Ok(args);
            }
            if !self.eat(&Tok::Comma) {
                return self.unexpected("',' or ';'");
            }
        }
    }

    pub(super) fn optional_arg(&mut self) -> Result<Arg, SyntaxError> {
        let pos = self.peek().pos;
        self.expect(Tok::Backslash)?;
        let name = self.ident("an optional argument name")?;
        let value = if self.eat(&Tok::Assign) {
            Some(self.expr()?)
        } else {
            None
        };
        Ok(Arg {
            name: Some(name),
            value,
            pos,
        })
    }
}
