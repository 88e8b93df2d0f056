//! Reads the figures back as a viewer would: the frames of the plotting
//! areas, the lines drawn in them and the legend entries, from the SVG text
//! plotters writes (one element per line), with no knowledge of the code
//! that drew them.

/// A plotting area's frame, pixels.
#[derive(Debug, Clone, Copy)]
pub struct Frame {
    pub x: f64,
    pub y: f64,
    pub w: f64,
    pub h: f64,
}

impl Frame {
    fn contains(&self, (x, y): (f64, f64)) -> bool {
        x >= self.x - 0.5
            && x <= self.x + self.w + 0.5
            && y >= self.y - 0.5
            && y <= self.y + self.h + 0.5
    }
}

/// One `<polyline>`.
#[derive(Debug, Clone)]
pub struct Poly {
    pub color: String,
    pub width: u32,
    pub points: Vec<(f64, f64)>,
}

/// How a legend swatch is stroked.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Look {
    Solid,
    Dashed,
    Dotted,
    Dot,
}

/// One legend entry: its swatch and its text.
#[derive(Debug, Clone)]
pub struct Entry {
    pub color: String,
    pub width: u32,
    pub look: Look,
    pub text: String,
    pub y: f64,
}

pub struct Svg {
    pub frames: Vec<Frame>,
    pub polys: Vec<Poly>,
    /// `(cx, cy, colour)` of every filled circle.
    pub circles: Vec<(f64, f64, String)>,
    /// `(x, y, text)`.
    pub texts: Vec<(f64, f64, String)>,
}

fn attr<'a>(line: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let i = line.find(&key)? + key.len();
    let j = line[i..].find('"')?;
    Some(&line[i..i + j])
}

fn num(line: &str, name: &str) -> f64 {
    attr(line, name)
        .and_then(|v| v.parse().ok())
        .unwrap_or(f64::NAN)
}

pub fn parse(text: &str) -> Svg {
    let mut svg = Svg {
        frames: Vec::new(),
        polys: Vec::new(),
        circles: Vec::new(),
        texts: Vec::new(),
    };
    let mut lines = text.lines().peekable();
    while let Some(line) = lines.next() {
        let line = line.trim();
        if line.starts_with("<rect") && attr(line, "fill") == Some("none") {
            svg.frames.push(Frame {
                x: num(line, "x"),
                y: num(line, "y"),
                w: num(line, "width"),
                h: num(line, "height"),
            });
        } else if line.starts_with("<polyline") {
            let points = attr(line, "points")
                .unwrap_or("")
                .split_whitespace()
                .filter_map(|p| {
                    let (a, b) = p.split_once(',')?;
                    Some((a.parse().ok()?, b.parse().ok()?))
                })
                .collect();
            svg.polys.push(Poly {
                color: attr(line, "stroke").unwrap_or("").to_string(),
                width: num(line, "stroke-width") as u32,
                points,
            });
        } else if line.starts_with("<circle") {
            svg.circles.push((
                num(line, "cx"),
                num(line, "cy"),
                attr(line, "fill").unwrap_or("").to_string(),
            ));
        } else if line.starts_with("<text") {
            let body = lines.next().unwrap_or("").trim().to_string();
            svg.texts.push((num(line, "x"), num(line, "y"), body));
        }
    }
    svg
}

impl Svg {
    fn frame_of(&self, p: &Poly) -> Option<usize> {
        let first = *p.points.first()?;
        self.frames.iter().position(|f| f.contains(first))
    }

    /// The legend entries of frame `i`: swatches right of it, in its band
    /// of rows, grouped by row; each with the text written on that row.
    pub fn legend(&self, i: usize) -> Vec<Entry> {
        let f = self.frames[i];
        let right = f.x + f.w;
        // The legend column starts right of the frame and ends at the next
        // frame to the right (if any) on the same rows.
        let end = self
            .frames
            .iter()
            .filter(|g| g.x > right && (g.y - f.y).abs() < 1.0)
            .map(|g| g.x)
            .fold(f64::INFINITY, f64::min);
        let in_col =
            |x: f64, y: f64| x > right + 1.0 && x < end && y >= f.y - 40.0 && y <= f.y + f.h;
        let mut rows: Vec<(f64, Vec<&Poly>)> = Vec::new();
        for p in &self.polys {
            let (Some(a), Some(b)) = (p.points.first(), p.points.last()) else {
                continue;
            };
            if p.points.len() != 2 || a.1 != b.1 || !in_col(a.0, a.1) || !in_col(b.0, b.1) {
                continue;
            }
            match rows.iter_mut().find(|(y, _)| *y == a.1) {
                Some((_, v)) => v.push(p),
                None => rows.push((a.1, vec![p])),
            }
        }
        let mut entries = Vec::new();
        let text_at = |y: f64| {
            self.texts
                .iter()
                .find(|(x, ty, _)| in_col(*x, y) && (ty + 7.0 - y).abs() < 1.5)
                .map(|t| t.2.clone())
                .unwrap_or_default()
        };
        for (y, segs) in rows {
            // A row's swatch is its first colour's segments (a diverged
            // series adds a cross of the same colour).
            let c = &segs[0].color;
            let horiz: Vec<&&Poly> = segs.iter().filter(|p| &p.color == c).collect();
            let len = |p: &Poly| (p.points[1].0 - p.points[0].0).abs();
            let look = match horiz.len() {
                1 if len(horiz[0]) > 20.0 => Look::Solid,
                2 => Look::Dashed,
                n if n >= 4 => Look::Dotted,
                _ => continue,
            };
            entries.push(Entry {
                color: c.clone(),
                width: horiz[0].width,
                look,
                text: text_at(y),
                y,
            });
        }
        for &(cx, cy, ref color) in &self.circles {
            if in_col(cx, cy) && cx - right < 30.0 {
                entries.push(Entry {
                    color: color.clone(),
                    width: 0,
                    look: Look::Dot,
                    text: text_at(cy),
                    y: cy,
                });
            }
        }
        entries
    }

    /// The lines drawn inside frame `i` (more than one point, not the
    /// black hairlines of the axes and ticks).
    pub fn lines_in(&self, i: usize) -> Vec<&Poly> {
        self.polys
            .iter()
            .filter(|p| !(p.color == "#000000" && p.width <= 1))
            .filter(|p| p.points.len() >= 2 && self.frame_of(p) == Some(i))
            .collect()
    }
}

/// Checks one figure as a reader would, returning what is wrong:
/// - within a panel no two legend entries share colour and style;
/// - every line whose legend entry does not say it diverged (or is
///   unstable) stays off the frame's top and bottom edges: the axis range
///   covers it, a clipped one would run along the edge.
pub fn check(name: &str, text: &str) -> Vec<String> {
    let svg = parse(text);
    let mut problems = Vec::new();
    if svg.frames.is_empty() {
        problems.push(format!("{name}: no plotting frame found"));
    }
    for (i, f) in svg.frames.iter().enumerate() {
        let legend = svg.legend(i);
        for (a, ea) in legend.iter().enumerate() {
            for eb in &legend[a + 1..] {
                if ea.color == eb.color && ea.look == eb.look {
                    problems.push(format!(
                        "{name} panel {i}: `{}` and `{}` look alike ({} {:?})",
                        ea.text, eb.text, ea.color, ea.look
                    ));
                }
            }
        }
        let diverged = |c: &str| {
            legend.iter().any(|e| {
                e.color == c && (e.text.contains("diverged") || e.text.contains("unstable"))
            })
        };
        for p in svg.lines_in(i) {
            if diverged(&p.color) {
                continue;
            }
            let (top, bottom) = (f.y + 1.0, f.y + f.h - 1.0);
            if let Some(q) = p.points.iter().find(|q| q.1 <= top || q.1 >= bottom) {
                problems.push(format!(
                    "{name} panel {i}: a {} line reaches the frame's edge at ({}, {}): the axis does not cover it",
                    p.color, q.0, q.1
                ));
                break;
            }
        }
    }
    problems
}

/// Checks every figure written into `dir` except the fixed windows (the
/// z-plane and the Nyquist plot, where curves leave the window by design)
/// and returns how many it checked.
pub fn check_dir(dir: &std::path::Path) -> usize {
    let mut checked = 0;
    let mut problems = Vec::new();
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().to_string();
        if !name.ends_with(".svg") || name == "poles.svg" || name == "nyquist.svg" {
            continue;
        }
        problems.extend(check(&name, &std::fs::read_to_string(&p).unwrap()));
        checked += 1;
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    checked
}

/// Panics unless `svg` is well-formed XML as far as a text can be checked
/// without a parser: every tag closes in order, no text or attribute holds
/// a raw `<` or an `&` that does not start an entity, and no character XML
/// 1.0 forbids (controls other than tab, newline and carriage return).
pub fn assert_well_formed(svg: &str, path: &std::path::Path) {
    let shown = path.display();
    if let Some(c) = svg
        .chars()
        .find(|c| c.is_control() && !matches!(c, '\t' | '\n' | '\r'))
    {
        panic!("{shown}: U+{:04X} is not allowed in XML", c as u32);
    }
    let entity_ok = |rest: &str| {
        let end = rest.find(';').unwrap_or(usize::MAX);
        end < 12
            && (rest[1..end]
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || c == '#'))
    };
    let mut stack: Vec<String> = Vec::new();
    let mut rest = svg;
    while let Some(open) = rest.find('<') {
        let text = &rest[..open];
        for (i, _) in text.match_indices('&') {
            assert!(entity_ok(&text[i..]), "{shown}: a raw & in text: {text:?}");
        }
        let close = rest[open..].find('>').expect("an unclosed tag") + open;
        let tag = &rest[open + 1..close];
        assert!(!tag.contains('<'), "{shown}: a raw < in a tag: {tag:?}");
        for (i, _) in tag.match_indices('&') {
            assert!(entity_ok(&tag[i..]), "{shown}: a raw & in a tag: {tag:?}");
        }
        if let Some(name) = tag.strip_prefix('/') {
            let top = stack.pop().unwrap_or_default();
            assert_eq!(top, name.trim(), "{shown}: </{name}> closes <{top}>");
        } else if !(tag.starts_with('?') || tag.starts_with('!') || tag.ends_with('/')) {
            let name = tag.split_whitespace().next().unwrap_or("").to_string();
            stack.push(name);
        }
        rest = &rest[close + 1..];
    }
    assert!(stack.is_empty(), "{shown}: unclosed {stack:?}");
}
