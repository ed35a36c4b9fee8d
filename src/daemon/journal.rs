//! The append-only journal of the demonstration in progress: one JSON object a line, each
//! appended with an fsync before the daemon acts on it, so that after a kill -9 at any
//! moment a restart replays exactly the events that were acknowledged. A line cut short by a
//! crash (the only damage an append can suffer) is recognised by not parsing and not ending
//! in a newline, and is cut off; any other unreadable line stops the replay with the file
//! and line named, because guessing past it could lose or double a part.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error("{path}: {cause}")]
    Io {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error(
        "{path}:{line}: unreadable journal entry ({message}); move the file aside to start afresh"
    )]
    Corrupt {
        path: PathBuf,
        line: usize,
        message: String,
    },
}

/// A part as observed, as the scene format writes it (formats.md §2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObservedPart {
    pub id: String,
    #[serde(rename = "type")]
    pub type_name: String,
    pub observed: crate::plan::PoseRecord,
    pub sigma_t: f64,
    pub sigma_r: f64,
    /// The vision's reference image taken when this part was seen (file
    /// `vision/ref-<tag>.bin` in the state directory), so a restart measures the next
    /// change against the table as it was with this part on it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "ev", rename_all = "snake_case")]
pub enum Entry {
    /// A new demonstration begins; `demo` names it from here on.
    Start {
        demo: String,
    },
    Part {
        part: ObservedPart,
    },
    /// The operator took back the part last added.
    Undo {
        part: String,
    },
    /// The vision took the table as it is now as its reference, with no part added (at
    /// the start of a demonstration or after an undo); `tag` names the image's file.
    Reference {
        tag: String,
    },
    /// What the graph held after the last change (an audit trail; replay recomputes it).
    Decision {
        parts: usize,
        relations: Vec<String>,
    },
    /// The operator (or the idle trigger) finished the demonstration.
    Finish,
    /// The RAPID module was written (atomically) to `path`.
    Program {
        module: String,
        #[serde(default)]
        entry: String,
        path: String,
        bytes: usize,
    },
    /// The module is about to go to the controller. Without an `executed` after it, a
    /// restart cannot know whether it ran, and does not send it again by itself.
    Sending {
        module: String,
    },
    /// The controller's verdict: ran to its end (`ok`), or failed. `nothing_ran` marks a
    /// failure before the module was committed (unreachable, dropped mid-transfer): it is
    /// safe to send again, and the daemon does, with backoff.
    Executed {
        ok: bool,
        detail: String,
        #[serde(default)]
        nothing_ran: bool,
    },
    /// The plan or the emitter failed: nothing to send.
    Failed {
        stage: String,
        detail: String,
    },
}

pub struct Journal {
    path: PathBuf,
    file: File,
}

impl Journal {
    /// Opens (creating) the journal and replays it: the entries already acknowledged.
    pub fn open(path: &Path) -> Result<(Journal, Vec<Entry>), JournalError> {
        let io = |cause| JournalError::Io {
            path: path.to_path_buf(),
            cause,
        };
        let mut file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(path)
            .map_err(io)?;
        let mut entries = Vec::new();
        let mut good_len = 0u64;
        {
            let mut reader = BufReader::new(&file);
            let mut line = String::new();
            let mut n = 0;
            loop {
                line.clear();
                let read = reader.read_line(&mut line).map_err(io)?;
                if read == 0 {
                    break;
                }
                n += 1;
                let complete = line.ends_with('\n');
                match serde_json::from_str::<Entry>(line.trim_end()) {
                    Ok(e) if complete => {
                        entries.push(e);
                        good_len += read as u64;
                    }
                    // The whole entry made it but its newline did not: keep it.
                    Ok(e) => {
                        entries.push(e);
                        good_len += read as u64;
                        file.write_all(b"\n").map_err(io)?;
                        good_len += 1;
                        break;
                    }
                    Err(_) if !complete => break, // torn tail
                    Err(e) => {
                        return Err(JournalError::Corrupt {
                            path: path.to_path_buf(),
                            line: n,
                            message: e.to_string(),
                        })
                    }
                }
            }
        }
        if file.metadata().map_err(io)?.len() > good_len {
            file.set_len(good_len).map_err(io)?;
        }
        file.seek(SeekFrom::End(0)).map_err(io)?;
        file.sync_all().map_err(io)?;
        Ok((
            Journal {
                path: path.to_path_buf(),
                file,
            },
            entries,
        ))
    }

    /// Appends one entry and returns only once it is on disk.
    pub fn append(&mut self, e: &Entry) -> Result<(), JournalError> {
        let mut line = serde_json::to_string(e).expect("journal entries serialise");
        line.push('\n');
        let io = |cause| JournalError::Io {
            path: self.path.clone(),
            cause,
        };
        self.file.write_all(line.as_bytes()).map_err(io)?;
        self.file.sync_data().map_err(io)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Ends this journal: it moves to `archive` (atomically) and a fresh one takes its
    /// place. Used when a demonstration is over, so the journal only ever holds one.
    pub fn rotate(&mut self, archive: &Path) -> Result<(), JournalError> {
        let io = |p: &Path| {
            let p = p.to_path_buf();
            move |cause| JournalError::Io { path: p, cause }
        };
        if let Some(dir) = archive.parent() {
            std::fs::create_dir_all(dir).map_err(io(dir))?;
        }
        std::fs::rename(&self.path, archive).map_err(io(archive))?;
        let file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(&self.path)
            .map_err(io(&self.path))?;
        if let Some(dir) = self.path.parent() {
            sync_dir(dir).map_err(io(dir))?;
        }
        self.file = file;
        Ok(())
    }
}

/// Writes `bytes` to `path` so that a reader sees either the old file or the whole new
/// one: temporary file, fsync, rename, fsync of the folder.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    let tmp = dir.join(format!(
        ".{}.tmp{}",
        path.file_name()
            .map(|n| n.to_string_lossy())
            .unwrap_or_default(),
        std::process::id()
    ));
    {
        let mut f = File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)?;
    sync_dir(dir)
}

fn sync_dir(dir: &Path) -> std::io::Result<()> {
    File::open(dir)?.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn part(id: &str) -> Entry {
        Entry::Part {
            part: ObservedPart {
                id: id.into(),
                type_name: "cube".into(),
                observed: crate::plan::PoseRecord {
                    t: [1.0, 2.0, 3.0],
                    q: [1.0, 0.0, 0.0, 0.0],
                },
                sigma_t: 2.0,
                sigma_r: 2.0,
                reference: None,
            },
        }
    }

    fn tmp(name: &str) -> (crate::daemon::Scratch, PathBuf) {
        let d = crate::daemon::Scratch::new("teachcell-journal", name);
        let p = d.join("journal.jsonl");
        (d, p)
    }

    #[test]
    fn replays_what_was_appended() {
        let (_dir, p) = tmp("replay");
        {
            let (mut j, e) = Journal::open(&p).unwrap();
            assert!(e.is_empty());
            j.append(&Entry::Start { demo: "d1".into() }).unwrap();
            j.append(&part("cube1")).unwrap();
        }
        let (_, e) = Journal::open(&p).unwrap();
        assert_eq!(e, vec![Entry::Start { demo: "d1".into() }, part("cube1")]);
    }

    #[test]
    fn a_torn_tail_at_every_cut_is_dropped_and_nothing_else() {
        let (_dir, p) = tmp("torn");
        {
            let (mut j, _) = Journal::open(&p).unwrap();
            j.append(&Entry::Start { demo: "d1".into() }).unwrap();
            j.append(&part("cube1")).unwrap();
        }
        let full = std::fs::read(&p).unwrap();
        let first_len = full.iter().position(|&b| b == b'\n').unwrap() + 1;
        for cut in first_len..full.len() {
            std::fs::write(&p, &full[..cut]).unwrap();
            let (mut j, e) = Journal::open(&p).unwrap();
            // The second entry survives only when all of its JSON made it.
            let expect_second = cut >= full.len() - 1;
            assert_eq!(e.len(), 1 + expect_second as usize, "cut at {cut}");
            j.append(&part("cube2")).unwrap();
            drop(j);
            let (_, e) = Journal::open(&p).unwrap();
            assert_eq!(e.last(), Some(&part("cube2")), "cut at {cut}");
            assert_eq!(e.len(), 2 + expect_second as usize);
        }
    }

    #[test]
    fn damage_in_the_middle_is_an_error_naming_the_line() {
        let (_dir, p) = tmp("corrupt");
        std::fs::write(
            &p,
            "{\"ev\":\"start\",\"demo\":\"d\"}\ngarbage\n{\"ev\":\"finish\"}\n",
        )
        .unwrap();
        let e = Journal::open(&p).err().unwrap();
        assert!(e.to_string().contains("journal.jsonl:2:"), "{e}");
    }

    #[test]
    fn rotation_archives_and_starts_empty() {
        let (_dir, p) = tmp("rotate");
        let (mut j, _) = Journal::open(&p).unwrap();
        j.append(&Entry::Finish).unwrap();
        let arch = p.parent().unwrap().join("demos/d1.jsonl");
        j.rotate(&arch).unwrap();
        j.append(&Entry::Start { demo: "d2".into() }).unwrap();
        drop(j);
        assert_eq!(
            std::fs::read_to_string(&arch).unwrap(),
            "{\"ev\":\"finish\"}\n"
        );
        let (_, e) = Journal::open(&p).unwrap();
        assert_eq!(e, vec![Entry::Start { demo: "d2".into() }]);
    }
}
