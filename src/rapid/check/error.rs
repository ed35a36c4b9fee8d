//! Why a module did not load: a kind that says which rule it broke, mapped to the sim's
//! error numbers, at the line and column the controller would report. One place for the
//! rejections, so every check names them alike.

use crate::rapid::ast::Pos;
use crate::rapid::SyntaxError;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoadErrorKind {
    Syntax,
    UnknownIdentifier,
    Duplicate,
    Type,
    Unnormalised,
    Arguments,
}

impl LoadErrorKind {
    /// The sim's error number for this rejection (docs/controller.md, "Error numbers").
    pub fn errno(self) -> i32 {
        match self {
            LoadErrorKind::Syntax => 40200,
            LoadErrorKind::UnknownIdentifier => 40201,
            LoadErrorKind::Duplicate => 40201,
            LoadErrorKind::Type => 40202,
            LoadErrorKind::Arguments => 40202,
            LoadErrorKind::Unnormalised => 40203,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{pos}: {msg}")]
pub struct LoadError {
    pub kind: LoadErrorKind,
    pub pos: Pos,
    pub msg: String,
}

impl From<SyntaxError> for LoadError {
    fn from(e: SyntaxError) -> Self {
        LoadError {
            kind: LoadErrorKind::Syntax,
            pos: e.pos,
            msg: e.msg,
        }
    }
}

pub(super) fn err<T>(
    kind: LoadErrorKind,
    pos: Pos,
    msg: impl Into<String>,
) -> Result<T, LoadError> {
    Err(LoadError {
        kind,
        pos,
        msg: msg.into(),
    })
}
