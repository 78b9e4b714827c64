//! Errors of a pipeline file and the helpers that place them: the line and column of a byte
//! offset, the table and field a TOML syntax error points at, and the value checks every table
//! shares.

use std::collections::BTreeMap;
use std::ops::Range;
use std::path::{Path, PathBuf};

use toml::Spanned;

/// An error in a pipeline file, with where it is.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}:{line}:{column}: {field}: {message}", file.display())]
pub struct ConfigError {
    /// The file.
    pub file: PathBuf,
    /// 1-based line.
    pub line: usize,
    /// 1-based column.
    pub column: usize,
    /// The field, as a path (`apps[0].inputs[1].topic`), or `(file)` for syntax errors.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

/// A value in the file with its byte range.
pub(super) type S<T> = Spanned<T>;

/// Line and column (1-based) of byte `offset` in `text`.
pub(super) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let column = before.rfind('\n').map_or(offset, |i| offset - i - 1) + 1;
    (line, column)
}

/// The file being validated and its text, to place errors.
pub(super) struct Ctx<'a> {
    /// The file (named in errors; relative paths in it are relative to its directory).
    pub(super) file: &'a Path,
    /// Its text.
    pub(super) text: &'a str,
}

impl Ctx<'_> {
    /// An error at `span` about `field`.
    pub(super) fn err(&self, span: Range<usize>, field: impl Into<String>, message: impl Into<String>) -> ConfigError {
        let (line, column) = line_col(self.text, span.start);
        ConfigError {
            file: self.file.to_owned(),
            line,
            column,
            field: field.into(),
            message: message.into(),
        }
    }
}

/// Whether `s` is a valid stream, app or pipeline name (1-64 of `[A-Za-z0-9_.-]`).
pub(super) fn valid_name(s: &str) -> bool {
    !s.is_empty() && s.len() <= 64 && s.bytes().all(|b| b.is_ascii_alphanumeric() || b"_-.".contains(&b))
}

/// The table a byte offset lies in, from the headers before it: `pipeline`, `sensors[1]`
/// (the second `[[sensors]]`), or empty at the top level.
pub(super) fn table_path(text: &str, offset: usize) -> String {
    let mut counts: BTreeMap<String, usize> = BTreeMap::new();
    let mut path = String::new();
    let mut pos = 0usize;
    for line in text.split_inclusive('\n') {
        if pos > offset {
            break;
        }
        pos += line.len();
        let l = line.trim();
        if let Some(name) = l
            .strip_prefix("[[")
            .and_then(|r| r.split_once("]]"))
            .map(|(n, _)| n.trim())
        {
            let n = counts.entry(name.to_string()).or_insert(0);
            path = format!("{name}[{}]", *n);
            *n += 1;
        } else if let Some(name) = l
            .strip_prefix('[')
            .and_then(|r| r.split_once(']'))
            .map(|(n, _)| n.trim())
        {
            // A sub-table of the last array element (`[sensors.params]`) keeps its index.
            path = match name.split_once('.') {
                Some((head, rest)) if counts.contains_key(head) => format!("{head}[{}].{rest}", counts[head] - 1),
                _ => name.to_string(),
            };
        }
    }
    path
}

/// The field a toml error points at (`sensors[1].drivr`), from its message and span.
pub(super) fn field_of_toml_error(text: &str, e: &toml::de::Error) -> String {
    let msg = e.message();
    let start = e.span().map(|s| s.start);
    let qualify = |key: &str| match start.map(|o| table_path(text, o)) {
        Some(t) if !t.is_empty() => format!("{t}.{key}"),
        _ => key.to_string(),
    };
    // serde's unknown/missing field messages quote the field name.
    for prefix in ["unknown field `", "missing field `"] {
        if let Some(rest) = msg.strip_prefix(prefix) {
            if let Some(end) = rest.find('`') {
                return qualify(&rest[..end]);
            }
        }
    }
    match start {
        Some(offset) => {
            // The key on the line of the error, if the line is `key = value`.
            let (line, _) = line_col(text, offset);
            let l = text.lines().nth(line - 1).unwrap_or("");
            match l.split_once('=') {
                Some((k, _)) if !k.trim().is_empty() && !k.contains('[') && !k.contains('{') => qualify(k.trim()),
                _ => "(file)".into(),
            }
        }
        None => "(file)".into(),
    }
}

/// The `direction` of a bridge table (`[[remote]]`, `[[ros]]`) named `table` (`remote[3]`):
/// `true` for `"out"`, `false` for `"in"`; and its `topics`, which must not be empty.
pub(super) fn direction_and_topics<T>(
    cx: &Ctx<'_>,
    table: &str,
    direction: &S<String>,
    topics: &S<Vec<T>>,
) -> Result<bool, ConfigError> {
    let outbound = match direction.get_ref().as_str() {
        "out" => true,
        "in" => false,
        other => {
            return Err(cx.err(
                direction.span(),
                format!("{table}.direction"),
                format!("{other:?}: use \"out\" or \"in\""),
            ))
        }
    };
    if topics.get_ref().is_empty() {
        return Err(cx.err(topics.span(), format!("{table}.topics"), "list at least one topic"));
    }
    Ok(outbound)
}

/// The integer `v` of `field`, which must lie in `[1, max]`.
pub(super) fn positive_int(cx: &Ctx<'_>, v: &S<i64>, field: &str, max: i64) -> Result<u32, ConfigError> {
    let x = *v.get_ref();
    if x < 1 || x > max {
        return Err(cx.err(v.span(), field, format!("must be between 1 and {max}, got {x}")));
    }
    Ok(x as u32)
}
