//! Initial values of data: what uninitialised data holds, and the constant expressions a
//! declaration may give. Evaluated at load time, before any routine runs, so bad initial
//! values are load errors and the interpreter starts from values already typed.

use super::error::{err, LoadErrorKind};
use super::{Global, LoadError};
use crate::rapid::ast::*;
use crate::rapid::value::{self, Value};
use std::collections::HashMap;

/// The value of uninitialised data: zeros, FALSE, empty strings.
pub fn default_value(ty: &str) -> Value {
    match ty {
        "num" => Value::Num(0.0),
        "bool" => Value::Bool(false),
        "string" => Value::Str(String::new()),
        _ => Value::Rec(
            value::record_fields(ty)
                .unwrap_or(&[])
                .iter()
                .map(|(_, t)| default_value(t))
                .collect(),
        ),
    }
}

/// Evaluates an initial value: literals, aggregates, other data, unary minus and the
/// arithmetic operators.
pub(super) fn const_eval(
    e: &Expr,
    globals: &[Global],
    names: &HashMap<String, usize>,
) -> Result<(Value, Option<&'static str>), LoadError> {
    let typ = |msg: String| LoadError {
        kind: LoadErrorKind::Type,
        pos: e.pos,
        msg,
    };
    Ok(match &e.kind {
        ExprKind::Num(v) => (Value::Num(*v), None),
        ExprKind::Str(s) => (Value::Str(s.clone()), None),
        ExprKind::Bool(b) => (Value::Bool(*b), None),
        ExprKind::Agg(items) => (
            Value::Rec(
                items
                    .iter()
                    .map(|i| const_eval(i, globals, names).map(|(v, _)| v))
                    .collect::<Result<_, _>>()?,
            ),
            None,
        ),
        ExprKind::Ident(n) => match names.get(&n.to_ascii_lowercase()) {
            Some(&i) => (globals[i].value.clone(), Some(globals[i].ty)),
            None => {
                return err(
                    LoadErrorKind::UnknownIdentifier,
                    e.pos,
                    format!("unknown identifier {n}"),
                )
            }
        },
        ExprKind::Unary(UnOp::Neg, inner) => match const_eval(inner, globals, names)?.0 {
            Value::Num(v) => (Value::Num(-v), None),
            other => return Err(typ(format!("'-' applied to {}", value::describe(&other)))),
        },
        ExprKind::Binary(op, a, b) => {
            let (x, y) = (
                const_eval(a, globals, names)?.0,
                const_eval(b, globals, names)?.0,
            );
            match (x, y) {
                (Value::Num(x), Value::Num(y)) => (
                    Value::Num(match op {
                        BinOp::Add => x + y,
                        BinOp::Sub => x - y,
                        BinOp::Mul => x * y,
                        BinOp::Div if y != 0.0 => x / y,
                        _ => return Err(typ("operator not allowed in an initial value".into())),
                    }),
                    None,
                ),
                _ => return Err(typ("operator on non-numbers in an initial value".into())),
            }
        }
        _ => {
            return Err(typ(
                "an initial value must be a literal, an aggregate or other data".into(),
            ))
        }
    })
}
