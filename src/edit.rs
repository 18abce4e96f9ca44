//! Typed edits of a TOML file: a variant of a pipeline or calibration file made by setting keys,
//! not by replacing text. A key that is not where the edit says is an error at once, so a variant
//! cannot silently stay the unedited file when the original changes (the small demo, the tests'
//! fixtures).
//!
//! A path is keys joined by `.`; inside an array of tables a segment is an index (`object.2`) or the
//! table's `name` (`scene.object.ball.material`).

use toml::{Table, Value};

/// A TOML document being edited.
#[derive(Debug, Clone, PartialEq)]
pub struct TomlEdit(Table);

/// Where an edit went wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EditError {
    /// The text is not TOML.
    #[error("not TOML: {0}")]
    Parse(String),
    /// A segment of the path names nothing.
    #[error("{path}: no {segment:?} there")]
    Missing {
        /// The whole path.
        path: String,
        /// The segment that names nothing.
        segment: String,
    },
    /// [`TomlEdit::add`] of a key that is already there.
    #[error("{path}: already set (use set)")]
    Exists {
        /// The whole path.
        path: String,
    },
}

impl TomlEdit {
    /// Parse `text`.
    ///
    /// # Errors
    /// [`EditError::Parse`] if it is not TOML.
    pub fn parse(text: &str) -> Result<Self, EditError> {
        text.parse::<Table>()
            .map(Self)
            .map_err(|e| EditError::Parse(e.to_string()))
    }

    /// Replace the value at `path`, which must exist.
    ///
    /// # Errors
    /// [`EditError::Missing`] if it does not.
    pub fn set(mut self, path: &str, value: impl Into<Value>) -> Result<Self, EditError> {
        let (parent, key) = self.parent(path)?;
        match parent.get_mut(key) {
            Some(v) => *v = value.into(),
            None => return Err(missing(path, key)),
        }
        Ok(self)
    }

    /// Add a key at `path` whose parent table exists and which does not.
    ///
    /// # Errors
    /// [`EditError::Missing`] for a missing parent, [`EditError::Exists`] if the key is there.
    pub fn add(mut self, path: &str, value: impl Into<Value>) -> Result<Self, EditError> {
        let (parent, key) = self.parent(path)?;
        if parent.contains_key(key) {
            return Err(EditError::Exists { path: path.into() });
        }
        parent.insert(key.to_string(), value.into());
        Ok(self)
    }

    /// Remove the key at `path`, which must exist.
    ///
    /// # Errors
    /// [`EditError::Missing`] if it does not.
    pub fn remove(mut self, path: &str) -> Result<Self, EditError> {
        let (parent, key) = self.parent(path)?;
        parent.remove(key).ok_or_else(|| missing(path, key))?;
        Ok(self)
    }

    /// The value at `path`, if there is one.
    pub fn get(&self, path: &str) -> Option<&Value> {
        let mut v: Option<&Value> = None;
        let mut table = &self.0;
        for seg in path.split('.') {
            let next = match v {
                None => table.get(seg),
                Some(Value::Table(t)) => t.get(seg),
                Some(Value::Array(a)) => element(a, seg),
                Some(_) => None,
            }?;
            if let Value::Table(t) = next {
                table = t;
            }
            v = Some(next);
        }
        v
    }

    /// The edited document as TOML text (comments and layout are not kept).
    pub fn text(&self) -> String {
        toml::to_string(&self.0).expect("a parsed TOML table serializes")
    }

    /// The table that holds the last segment of `path`, and that segment.
    fn parent<'p>(&mut self, path: &'p str) -> Result<(&mut Table, &'p str), EditError> {
        let (head, key) = match path.rsplit_once('.') {
            Some((h, k)) => (Some(h), k),
            None => (None, path),
        };
        let mut table = &mut self.0;
        let mut segs = head.into_iter().flat_map(|h| h.split('.')).peekable();
        while let Some(seg) = segs.next() {
            let mut next = table.get_mut(seg).ok_or_else(|| missing(path, seg))?;
            // An array of tables: the next segment picks the element.
            if let Value::Array(a) = next {
                let pick = segs.next().ok_or_else(|| missing(path, key))?;
                let i = index_of(a, pick).ok_or_else(|| missing(path, pick))?;
                next = &mut a[i];
            }
            table = next.as_table_mut().ok_or_else(|| missing(path, seg))?;
        }
        Ok((table, key))
    }
}

/// A value that is TOML text (`"{ frames = 400 }"`, `"[1.5, 0.78, 0.74]"`).
///
/// # Panics
/// If `text` is not a TOML value (a bug in the caller's literal).
pub fn value(text: &str) -> Value {
    let t: Table = format!("v = {text}")
        .parse()
        .unwrap_or_else(|e| panic!("{text:?} is not a TOML value: {e}"));
    t["v"].clone()
}

fn missing(path: &str, segment: &str) -> EditError {
    EditError::Missing {
        path: path.into(),
        segment: segment.into(),
    }
}

/// The index in an array of tables named by `seg`: an index, or that of the table whose `name` is
/// `seg`.
fn index_of(a: &[Value], seg: &str) -> Option<usize> {
    match seg.parse::<usize>() {
        Ok(i) => (i < a.len()).then_some(i),
        Err(_) => a
            .iter()
            .position(|v| v.get("name").and_then(Value::as_str) == Some(seg)),
    }
}

/// The element of an array of tables named by `seg` (see [`index_of`]).
fn element<'a>(a: &'a [Value], seg: &str) -> Option<&'a Value> {
    index_of(a, seg).map(|i| &a[i])
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "[dome]\ncells = 400\n\n[[scene.object]]\nname = \"ball\"\nmaterial = { albedo = [0.78, 0.78, 0.74] }\n";

    #[test]
    fn set_add_remove_and_their_errors() {
        let e = TomlEdit::parse(TEXT).unwrap();
        let t = e
            .clone()
            .set("dome.cells", 100)
            .unwrap()
            .set(
                "scene.object.ball.material.albedo",
                value("[1.5, 0.78, 0.74]"),
            )
            .unwrap()
            .add("dome.strato", 3)
            .unwrap();
        let back = TomlEdit::parse(&t.text()).unwrap();
        assert_eq!(back.get("dome.cells"), Some(&Value::Integer(100)));
        assert_eq!(back.get("dome.strato"), Some(&Value::Integer(3)));
        assert_eq!(
            back.get("scene.object.0.material.albedo"),
            Some(&value("[1.5, 0.78, 0.74]"))
        );
        assert!(matches!(
            e.clone().set("dome.cels", 1),
            Err(EditError::Missing { .. })
        ));
        assert!(matches!(
            e.clone().set("domes.cells", 1),
            Err(EditError::Missing { .. })
        ));
        assert!(matches!(
            e.clone().set("scene.object.chair.name", "x"),
            Err(EditError::Missing { .. })
        ));
        assert!(matches!(
            e.clone().add("dome.cells", 1),
            Err(EditError::Exists { .. })
        ));
        assert!(
            e.clone()
                .remove("dome.cells")
                .unwrap()
                .get("dome.cells")
                .is_none()
        );
        assert!(matches!(
            e.remove("dome.nothing"),
            Err(EditError::Missing { .. })
        ));
    }
}
