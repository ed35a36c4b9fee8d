//! The built-in instructions and functions a module may call, with their required
//! argument counts and the optional arguments and switches they take: the controller's
//! vocabulary, kept apart from the checks that consult it.

/// A built-in instruction or function: required argument count and the optional
/// arguments/switches it takes.
pub struct Builtin {
    pub name: &'static str,
    pub required: usize,
    pub optional: &'static [&'static str],
}

const MOVE_OPT: &[&str] = &["T", "V", "Z", "WObj", "Conc", "ID", "Inpos"];

pub const INSTRUCTIONS: &[Builtin] = &[
    Builtin {
        name: "MoveJ",
        required: 4,
        optional: MOVE_OPT,
    },
    Builtin {
        name: "MoveL",
        required: 4,
        optional: MOVE_OPT,
    },
    Builtin {
        name: "MoveAbsJ",
        required: 4,
        optional: &["T", "V", "Z", "WObj", "Conc", "NoEOffs", "ID"],
    },
    Builtin {
        name: "SetDO",
        required: 2,
        optional: &["SDelay", "Sync"],
    },
    Builtin {
        name: "WaitDI",
        required: 2,
        optional: &["MaxTime", "TimeFlag"],
    },
    Builtin {
        name: "WaitTime",
        required: 1,
        optional: &["InPos"],
    },
    Builtin {
        name: "TPWrite",
        required: 1,
        optional: &["Num", "Bool"],
    },
    Builtin {
        name: "TPErase",
        required: 0,
        optional: &[],
    },
    Builtin {
        name: "ConfJ",
        required: 0,
        optional: &["On", "Off"],
    },
    Builtin {
        name: "ConfL",
        required: 0,
        optional: &["On", "Off"],
    },
    Builtin {
        name: "Stop",
        required: 0,
        optional: &["NoRegain"],
    },
];

pub const FUNCTIONS: &[Builtin] = &[
    Builtin {
        name: "Offs",
        required: 4,
        optional: &[],
    },
    Builtin {
        name: "RelTool",
        required: 4,
        optional: &["Rx", "Ry", "Rz"],
    },
    Builtin {
        name: "Abs",
        required: 1,
        optional: &[],
    },
    Builtin {
        name: "Sqrt",
        required: 1,
        optional: &[],
    },
];

pub fn find_builtin<'a>(table: &'a [Builtin], name: &str) -> Option<&'a Builtin> {
    table.iter().find(|b| b.name.eq_ignore_ascii_case(name))
}
