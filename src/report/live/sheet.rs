//! The live view as one file for the state directory: an operator who opens `live.svg`
//! (a browser, an image viewer, a file manager's preview) sees what the page shows — the
//! station's status, the latest settled frame with its area of change outlined (the frame
//! itself is `live-frame.png` beside it), the plan, the controller's progress and
//! verdicts, and the report picture of the parts and relations. Written atomically.

use super::{aoc_polygon, LiveState, Snapshot};
use crate::catalog::Catalog;
use crate::report::svg;
use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};

/// Name of the sheet `write_snapshot` keeps in its directory.
pub const PICTURE_FILE: &str = "live.svg";
/// The frame the sheet refers to, beside it.
pub const FRAME_FILE: &str = "live-frame.png";

const FONT: f64 = 13.0;
const LINE: f64 = 17.0;
const FRAME_W: f64 = 480.0;
const GAP: f64 = 16.0;
/// Longest text line on the sheet, characters; longer ones end in "…".
const MAX_CHARS: usize = 120;
/// Around everything.
const MARGIN: f64 = 12.0;

/// The sheet of a snapshot as SVG, or why the report picture could not be drawn.
pub fn sheet(snap: &Snapshot) -> Result<String, String> {
    let picture = snap.picture.as_ref().map_err(Clone::clone)?;
    let (pw, ph) = size_of(picture).ok_or("the report picture has no width and height")?;

    let mut lines: Vec<(&str, String)> = vec![("h", snap.status.clone())];
    lines.push((
        "h",
        if snap.plan_preview {
            "plan (preview of the parts so far)".into()
        } else {
            "plan".into()
        },
    ));
    match (&snap.plan, &snap.plan_error) {
        (Some(steps), _) if !steps.is_empty() => {
            for (k, s) in steps.iter().enumerate() {
                lines.push(("", format!("{}. {s}", k + 1)));
            }
        }
        (_, Some(e)) => lines.push(("off", format!("no plan: {e}"))),
        _ => lines.push(("none", "no plan yet".into())),
    }
    lines.push(("h", "controller".into()));
    if snap.progress.is_empty() {
        lines.push(("none", "nothing sent yet".into()));
    }
    for p in &snap.progress {
        lines.push(("", p.clone()));
    }
    for v in &snap.verdicts {
        let mark = if v.ok { "ok" } else { "off" };
        lines.push((mark, format!("{}: {}", v.part, v.detail)));
    }

    let (frame_h, text_x) = match &snap.frame {
        Some(f) if snap.frame_png.is_some() && f.width > 0 => (
            FRAME_W * f.height as f64 / f.width as f64 + LINE,
            FRAME_W + GAP,
        ),
        _ => (0.0, 0.0),
    };
    let text_h = LINE * lines.len() as f64;
    let text_w = lines
        .iter()
        .map(|(_, l)| svg::text_width(&clip(l), FONT))
        .fold(0.0, f64::max);
    let top = frame_h.max(text_h) + GAP;
    let (w, h) = (
        (text_x + text_w).max(pw) + 2.0 * MARGIN,
        top + ph + 2.0 * MARGIN,
    );

    let mut out = String::with_capacity(picture.len() + 8192);
    let _ = write!(
        out,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"DejaVu Sans Mono, monospace\" font-size=\"{f}\">\n<rect width=\"100%\" height=\"100%\" fill=\"#ffffff\"/>\n<g transform=\"translate({m},{m})\">\n",
        w = svg::num(w),
        h = svg::num(h),
        f = svg::num(FONT),
        m = svg::num(MARGIN)
    );
    if let (Some(f), true) = (&snap.frame, frame_h > 0.0) {
        let (fw, fh) = (f.width as f64, f.height as f64);
        let _ = write!(
            out,
            "<svg class=\"frame\" x=\"0\" y=\"0\" width=\"{}\" height=\"{}\" viewBox=\"0 0 {} {}\"><image href=\"{FRAME_FILE}\" x=\"0\" y=\"0\" width=\"{}\" height=\"{}\"/>",
            svg::num(FRAME_W),
            svg::num(frame_h - LINE),
            svg::num(fw),
            svg::num(fh),
            svg::num(fw),
            svg::num(fh)
        );
        if let Some(aoc) = &f.aoc {
            out.push_str(&aoc_polygon(aoc, fw.max(fh)));
        }
        out.push_str("</svg>\n");
        svg::text(
            &mut out,
            0.0,
            frame_h - 4.0,
            "class=\"frame-note\"",
            &clip(&f.note),
        );
    }
    for (k, (class, l)) in lines.iter().enumerate() {
        let attrs = match *class {
            "h" => "font-weight=\"bold\"".to_string(),
            "ok" => "class=\"verdict ok\" fill=\"#007000\"".to_string(),
            "off" => "class=\"verdict off\" fill=\"#b00000\"".to_string(),
            "none" => "fill=\"#909090\"".to_string(),
            _ => String::new(),
        };
        svg::text(&mut out, text_x, LINE * (k as f64 + 0.8), &attrs, &clip(l));
    }
    // The report picture as it is, nested where it goes.
    out.push_str(&picture.replacen(
        "<svg ",
        &format!("<svg x=\"0\" y=\"{}\" ", svg::num(top)),
        1,
    ));
    out.push_str("\n</g>\n</svg>\n");
    Ok(out)
}

fn clip(s: &str) -> String {
    if s.chars().count() <= MAX_CHARS {
        return s.to_string();
    }
    let mut t: String = s.chars().take(MAX_CHARS - 1).collect();
    t.push('…');
    t
}

/// Width and height of an SVG's root element.
fn size_of(svg: &str) -> Option<(f64, f64)> {
    let head = &svg[svg.find("<svg")?..];
    let head = &head[..head.find('>')?];
    let attr = |name: &str| -> Option<f64> {
        let at = head.find(&format!(" {name}=\""))? + name.len() + 3;
        head[at..].split('"').next()?.parse().ok()
    };
    Some((attr("width")?, attr("height")?))
}

/// Writes `dir/live.svg`, and with `with_frame` the frame as `dir/live-frame.png` first
/// (the daemon passes it only when the frame changed), each atomically: temporary file in
/// the same directory, fsync, rename, fsync of the directory, so a reader never sees half a
/// file. A snapshot whose picture cannot be drawn is an error and leaves the previous sheet.
pub fn write_snapshot(dir: &Path, snap: &Snapshot, with_frame: bool) -> std::io::Result<PathBuf> {
    let text = sheet(snap).map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e))?;
    if let (true, Some(png)) = (with_frame, &snap.frame_png) {
        atomic(dir, FRAME_FILE, png)?;
    }
    atomic(dir, PICTURE_FILE, text.as_bytes())
}

/// The sheet of `state` written into `dir` (frame included), for callers without snapshots.
pub fn write_picture(dir: &Path, catalog: &Catalog, state: &LiveState) -> std::io::Result<PathBuf> {
    write_snapshot(dir, &Snapshot::of(catalog, state, 0), true)
}

fn atomic(dir: &Path, name: &str, bytes: &[u8]) -> std::io::Result<PathBuf> {
    let path = dir.join(name);
    let tmp = dir.join(format!(".{name}.tmp"));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, &path)?;
    std::fs::File::open(dir)?.sync_all()?;
    Ok(path)
}
