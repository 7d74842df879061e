//! Reading return vectors (points of a front) from CSV or JSON, for `diffmorl metrics`.
//!
//! - CSV: one vector a row, comma-separated; an optional first row of non-numeric
//!   column names is skipped; blank lines and lines starting with `#` are ignored.
//! - JSON: a list of lists of numbers, e.g. `[[1, 2], [3, 4]]`.
//!
//! Every row must have the same number of finite values.

use std::path::Path;

use crate::DataError;

fn fmt_err(path: &Path, message: String) -> DataError {
    DataError::Format {
        path: path.to_path_buf(),
        message,
    }
}

/// Reads points from `path` (`.json` → JSON, anything else → CSV).
pub fn read_points(path: &Path) -> Result<Vec<Vec<f64>>, DataError> {
    let text = std::fs::read_to_string(path).map_err(|e| DataError::Io {
        path: path.to_path_buf(),
        source: e,
    })?;
    let is_json = path
        .extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("json"));
    let points = if is_json {
        parse_json(path, &text)?
    } else {
        parse_csv(path, &text)?
    };
    if points.is_empty() {
        return Err(fmt_err(path, "contains no points".into()));
    }
    let d = points[0].len();
    if d == 0 {
        return Err(fmt_err(path, "point 0 has no coordinates".into()));
    }
    for (i, p) in points.iter().enumerate() {
        if p.len() != d {
            return Err(fmt_err(
                path,
                format!("point {i} has {} values, point 0 has {d}", p.len()),
            ));
        }
        if let Some(k) = p.iter().position(|v| !v.is_finite()) {
            return Err(fmt_err(
                path,
                format!(
                    "point {i}, coordinate {k} is {} (expected a finite number)",
                    p[k]
                ),
            ));
        }
    }
    Ok(points)
}

fn parse_json(path: &Path, text: &str) -> Result<Vec<Vec<f64>>, DataError> {
    let v: serde_json::Value =
        serde_json::from_str(text).map_err(|e| fmt_err(path, format!("invalid JSON: {e}")))?;
    let rows = v
        .as_array()
        .ok_or_else(|| fmt_err(path, "expected a JSON list of lists of numbers".into()))?;
    rows.iter()
        .enumerate()
        .map(|(i, row)| {
            row.as_array()
                .ok_or_else(|| fmt_err(path, format!("point {i} is not a list")))?
                .iter()
                .enumerate()
                .map(|(k, x)| {
                    x.as_f64().ok_or_else(|| {
                        fmt_err(
                            path,
                            format!("point {i}, coordinate {k} is not a number ({x})"),
                        )
                    })
                })
                .collect()
        })
        .collect()
}

fn parse_csv(path: &Path, text: &str) -> Result<Vec<Vec<f64>>, DataError> {
    let mut out = Vec::new();
    let mut first_data_line = true;
    for (lineno, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let cells: Vec<&str> = line.split(',').map(str::trim).collect();
        let parsed: Result<Vec<f64>, _> = cells.iter().map(|c| c.parse::<f64>()).collect();
        match parsed {
            Ok(row) => out.push(row),
            // A header is allowed only as the first non-blank line and only if no cell is a number.
            Err(_) if first_data_line && cells.iter().all(|c| c.parse::<f64>().is_err()) => {}
            Err(_) => {
                let bad = cells
                    .iter()
                    .find(|c| c.parse::<f64>().is_err())
                    .unwrap_or(&"");
                return Err(fmt_err(
                    path,
                    format!("line {}: '{bad}' is not a number", lineno + 1),
                ));
            }
        }
        first_data_line = false;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(name: &str, text: &str) -> (tempfile::TempDir, std::path::PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join(name);
        std::fs::write(&p, text).unwrap();
        (dir, p)
    }

    #[test]
    fn csv_with_and_without_header() {
        let (_d, p) = write("a.csv", "run,energy\n1,2\n\n3.5, 4\n");
        assert_eq!(
            read_points(&p).unwrap(),
            vec![vec![1.0, 2.0], vec![3.5, 4.0]]
        );
        let (_d, p) = write("b.csv", "# comment\n1,2\n");
        assert_eq!(read_points(&p).unwrap(), vec![vec![1.0, 2.0]]);
    }

    #[test]
    fn json_points() {
        let (_d, p) = write("a.json", "[[1, 2], [3, 4.5]]");
        assert_eq!(
            read_points(&p).unwrap(),
            vec![vec![1.0, 2.0], vec![3.0, 4.5]]
        );
    }

    #[test]
    fn bad_files_name_the_problem() {
        for (name, text, want) in [
            ("a.csv", "1,2\n3\n", "point 1 has 1 values"),
            ("b.csv", "1,2\nx,3\n", "line 2: 'x'"),
            ("c.csv", "", "no points"),
            ("d.json", "[[1,2],[3,\"a\"]]", "point 1, coordinate 1"),
            ("e.json", "{", "invalid JSON"),
            ("f.csv", "1,nan\n", "coordinate 1 is NaN"),
        ] {
            let (_d, p) = write(name, text);
            let e = read_points(&p).unwrap_err().to_string();
            assert!(e.contains(name) && e.contains(want), "{name}: {e}");
        }
    }
}
