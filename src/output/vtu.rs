//! A small hand-written writer for VTK XML `UnstructuredGrid` files (`.vtu`) and ParaView
//! collection files (`.pvd`) for time series.
//!
//! The files are written in the ASCII format of the VTK XML file formats (version 1.0,
//! `header_type="UInt64"`), which ParaView and VisIt open directly. Only bilinear
//! quadrilateral cells (`VTK_QUAD`, type 9) in the plane are supported; the points are
//! written with `z = 0`.
//!
//! The cells are given with their four vertex indices in the *lexicographic* order of the
//! reference cell, i.e. the vertices at `(0,0), (1,0), (0,1), (1,1)`. VTK wants the vertices
//! counter-clockwise, so the writer emits them in the order `0, 1, 3, 2`.
//!
//! Everything is validated before the file is created: array lengths, vertex indices, array
//! names, and that every coordinate and data value is finite. A violation is reported as
//! [`Error::Output`] naming the offending array, and no file is written.
//!
//! Floating-point values are written in the shortest representation that reads back to the
//! same `f64` (e.g. `1.25e-3`), so nothing is lost by the ASCII format.

use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use crate::error::{Error, Result};

/// VTK cell type of a bilinear quadrilateral.
pub const VTK_QUAD: u8 = 9;

/// A planar mesh of quadrilaterals, borrowed from the caller.
#[derive(Debug, Clone, Copy)]
pub struct VtuMesh<'a> {
    /// Vertex coordinates `(x, y)`.
    pub points: &'a [[f64; 2]],
    /// Vertex indices of each cell in *lexicographic* order of the reference cell:
    /// `(0,0), (1,0), (0,1), (1,1)`.
    pub cells: &'a [[usize; 4]],
}

/// One data array attached to the points or to the cells of a [`VtuMesh`].
///
/// Integer-valued fields (refinement level, boundary id, material id, ...) are passed as
/// [`DataArray::Scalar`]; they are written exactly since small integers are exact in `f64`.
#[derive(Debug, Clone, Copy)]
pub enum DataArray<'a> {
    /// One value per point (or cell).
    Scalar(&'a [f64]),
    /// A planar vector per point (or cell); written with three components and `z = 0`, so
    /// that ParaView treats it as a vector (glyphs, stream lines, "Warp By Vector").
    Vector2(&'a [[f64; 2]]),
}

impl DataArray<'_> {
    /// Number of tuples (points or cells) the array holds.
    pub fn len(&self) -> usize {
        match self {
            DataArray::Scalar(v) => v.len(),
            DataArray::Vector2(v) => v.len(),
        }
    }

    /// `true` if the array holds no tuples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Number of components written to the file (1 for scalars, 3 for vectors).
    pub fn n_components(&self) -> usize {
        match self {
            DataArray::Scalar(_) => 1,
            DataArray::Vector2(_) => 3,
        }
    }

    /// Index of the first tuple with a non-finite component, if any.
    fn first_non_finite(&self) -> Option<usize> {
        match self {
            DataArray::Scalar(v) => v.iter().position(|x| !x.is_finite()),
            DataArray::Vector2(v) => v
                .iter()
                .position(|x| !(x[0].is_finite() && x[1].is_finite())),
        }
    }
}

/// Writes `mesh` with the given point and cell data to `path` as an ASCII VTK XML
/// `UnstructuredGrid` file.
///
/// `point_data` arrays must have one entry per point, `cell_data` arrays one entry per cell.
/// Names must be non-empty and unique within `point_data` and within `cell_data`.
///
/// # Errors
/// [`Error::Output`] (naming the array) if an array has the wrong length, contains a NaN or
/// infinite value, a name is empty or repeated, a cell refers to a non-existent point or
/// there are no points; [`Error::Io`] if the file cannot be written. Validation happens
/// before the file is created.
pub fn write_vtu(
    path: &Path,
    mesh: &VtuMesh,
    point_data: &[(&str, DataArray)],
    cell_data: &[(&str, DataArray)],
) -> Result<()> {
    validate(path, mesh, point_data, cell_data)?;
    let file = File::create(path).map_err(|e| Error::io(path, e))?;
    let mut w = BufWriter::new(file);
    write_body(&mut w, mesh, point_data, cell_data).map_err(|e| Error::io(path, e))?;
    w.flush().map_err(|e| Error::io(path, e))?;
    Ok(())
}

/// Writes a ParaView collection file (`.pvd`) listing one `.vtu` file per time step.
///
/// `entries` are `(time, file name)`; the file names are written as given and are resolved by
/// ParaView relative to the directory of the `.pvd` file, so pass names relative to it (e.g.
/// `"solution_0007.vtu"`). ParaView sorts the entries by time.
///
/// # Errors
/// [`Error::Output`] if a time is not finite or a file name is empty; [`Error::Io`] if the
/// file cannot be written.
pub fn write_pvd(path: &Path, entries: &[(f64, String)]) -> Result<()> {
    for (i, (t, name)) in entries.iter().enumerate() {
        if !t.is_finite() {
            return Err(Error::Output(format!(
                "{}: time of entry {i} (`{name}`) is not finite ({t})",
                path.display()
            )));
        }
        if name.is_empty() {
            return Err(Error::Output(format!(
                "{}: file name of entry {i} is empty",
                path.display()
            )));
        }
    }
    let mut s = String::with_capacity(200 + 80 * entries.len());
    s.push_str("<?xml version=\"1.0\"?>\n");
    s.push_str("<VTKFile type=\"Collection\" version=\"0.1\" byte_order=\"LittleEndian\">\n");
    s.push_str("  <Collection>\n");
    for (t, name) in entries {
        let _ = writeln!(
            s,
            "    <DataSet timestep=\"{}\" group=\"\" part=\"0\" file=\"{}\"/>",
            fmt_f64(*t),
            xml_escape(name)
        );
    }
    s.push_str("  </Collection>\n</VTKFile>\n");
    std::fs::write(path, s).map_err(|e| Error::io(path, e))
}

fn validate(
    path: &Path,
    mesh: &VtuMesh,
    point_data: &[(&str, DataArray)],
    cell_data: &[(&str, DataArray)],
) -> Result<()> {
    let err = |msg: String| Err(Error::Output(format!("{}: {msg}", path.display())));
    let n_points = mesh.points.len();
    if n_points == 0 {
        return err("the mesh has no points".into());
    }
    if let Some(i) = mesh
        .points
        .iter()
        .position(|p| !(p[0].is_finite() && p[1].is_finite()))
    {
        return err(format!(
            "array `Points`: point {i} has non-finite coordinates {:?}",
            mesh.points[i]
        ));
    }
    for (c, cell) in mesh.cells.iter().enumerate() {
        if let Some(&v) = cell.iter().find(|&&v| v >= n_points) {
            return err(format!(
                "array `connectivity`: cell {c} refers to point {v}, but there are only {n_points} points"
            ));
        }
    }
    for (kind, arrays, expected) in [
        ("point", point_data, n_points),
        ("cell", cell_data, mesh.cells.len()),
    ] {
        for (k, (name, array)) in arrays.iter().enumerate() {
            if name.trim().is_empty() {
                return err(format!("{kind} data array {k} has an empty name"));
            }
            if arrays[..k].iter().any(|(other, _)| other == name) {
                return err(format!("{kind} data array `{name}` is given twice"));
            }
            if array.len() != expected {
                return err(format!(
                    "{kind} data array `{name}` has {} entries, expected {expected} (one per {kind})",
                    array.len()
                ));
            }
            if let Some(i) = array.first_non_finite() {
                return err(format!(
                    "{kind} data array `{name}` has a non-finite value at {kind} {i}"
                ));
            }
        }
    }
    Ok(())
}

fn write_body<W: Write>(
    w: &mut W,
    mesh: &VtuMesh,
    point_data: &[(&str, DataArray)],
    cell_data: &[(&str, DataArray)],
) -> std::io::Result<()> {
    writeln!(w, "<?xml version=\"1.0\"?>")?;
    writeln!(
        w,
        "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">"
    )?;
    writeln!(w, "  <UnstructuredGrid>")?;
    writeln!(
        w,
        "    <Piece NumberOfPoints=\"{}\" NumberOfCells=\"{}\">",
        mesh.points.len(),
        mesh.cells.len()
    )?;

    write_attribute_section(w, "PointData", point_data)?;
    write_attribute_section(w, "CellData", cell_data)?;

    writeln!(w, "      <Points>")?;
    writeln!(
        w,
        "        <DataArray type=\"Float64\" Name=\"Points\" NumberOfComponents=\"3\" format=\"ascii\">"
    )?;
    let mut line = String::new();
    for p in mesh.points {
        line.clear();
        let _ = writeln!(line, "          {} {} 0", fmt_f64(p[0]), fmt_f64(p[1]));
        w.write_all(line.as_bytes())?;
    }
    writeln!(w, "        </DataArray>")?;
    writeln!(w, "      </Points>")?;

    writeln!(w, "      <Cells>")?;
    writeln!(
        w,
        "        <DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">"
    )?;
    for c in mesh.cells {
        // lexicographic (0,0),(1,0),(0,1),(1,1) -> counter-clockwise
        writeln!(w, "          {} {} {} {}", c[0], c[1], c[3], c[2])?;
    }
    writeln!(w, "        </DataArray>")?;
    writeln!(
        w,
        "        <DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">"
    )?;
    write_wrapped(w, (1..=mesh.cells.len()).map(|i| (4 * i).to_string()))?;
    writeln!(w, "        </DataArray>")?;
    writeln!(
        w,
        "        <DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">"
    )?;
    write_wrapped(
        w,
        std::iter::repeat_n(VTK_QUAD.to_string(), mesh.cells.len()),
    )?;
    writeln!(w, "        </DataArray>")?;
    writeln!(w, "      </Cells>")?;
    writeln!(w, "    </Piece>")?;
    writeln!(w, "  </UnstructuredGrid>")?;
    writeln!(w, "</VTKFile>")?;
    Ok(())
}

fn write_attribute_section<W: Write>(
    w: &mut W,
    tag: &str,
    arrays: &[(&str, DataArray)],
) -> std::io::Result<()> {
    if arrays.is_empty() {
        return Ok(());
    }
    // Mark the first scalar and the first vector array as the active ones.
    let first_scalar = arrays
        .iter()
        .find(|(_, a)| matches!(a, DataArray::Scalar(_)));
    let first_vector = arrays
        .iter()
        .find(|(_, a)| matches!(a, DataArray::Vector2(_)));
    write!(w, "      <{tag}")?;
    if let Some((name, _)) = first_scalar {
        write!(w, " Scalars=\"{}\"", xml_escape(name))?;
    }
    if let Some((name, _)) = first_vector {
        write!(w, " Vectors=\"{}\"", xml_escape(name))?;
    }
    writeln!(w, ">")?;
    for (name, array) in arrays {
        writeln!(
            w,
            "        <DataArray type=\"Float64\" Name=\"{}\" NumberOfComponents=\"{}\" format=\"ascii\">",
            xml_escape(name),
            array.n_components()
        )?;
        match array {
            DataArray::Scalar(v) => write_wrapped(w, v.iter().map(|x| fmt_f64(*x)))?,
            DataArray::Vector2(v) => {
                let mut line = String::new();
                for x in v.iter() {
                    line.clear();
                    let _ = writeln!(line, "          {} {} 0", fmt_f64(x[0]), fmt_f64(x[1]));
                    w.write_all(line.as_bytes())?;
                }
            }
        }
        writeln!(w, "        </DataArray>")?;
    }
    writeln!(w, "      </{tag}>")?;
    Ok(())
}

/// Writes the items separated by spaces, eight per line.
fn write_wrapped<W: Write, I: Iterator<Item = String>>(w: &mut W, items: I) -> std::io::Result<()> {
    let mut line = String::new();
    for (i, item) in items.enumerate() {
        if i % 8 == 0 {
            if !line.is_empty() {
                line.push('\n');
                w.write_all(line.as_bytes())?;
                line.clear();
            }
            line.push_str("          ");
        } else {
            line.push(' ');
        }
        line.push_str(&item);
    }
    if !line.is_empty() {
        line.push('\n');
        w.write_all(line.as_bytes())?;
    }
    Ok(())
}

/// Shortest round-trip representation; plain for "nice" magnitudes, exponent otherwise.
fn fmt_f64(x: f64) -> String {
    if x == 0.0 {
        "0".to_string()
    } else if (1e-4..1e15).contains(&x.abs()) {
        format!("{x}")
    } else {
        format!("{x:e}")
    }
}

fn xml_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c => out.push(c),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::PathBuf;

    fn temp_dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("eulerfsi_vtu_{name}_{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// 2x2 cells on the unit square, points numbered lexicographically (x fastest).
    fn mesh_2x2() -> (Vec<[f64; 2]>, Vec<[usize; 4]>) {
        let mut points = Vec::new();
        for j in 0..3 {
            for i in 0..3 {
                points.push([0.5 * i as f64, 0.5 * j as f64]);
            }
        }
        let mut cells = Vec::new();
        for j in 0..2 {
            for i in 0..2 {
                let v = 3 * j + i;
                cells.push([v, v + 1, v + 3, v + 4]);
            }
        }
        (points, cells)
    }

    /// Minimal well-formedness check: every element is closed in the right order, attribute
    /// values are quoted, there is exactly one root element, and text contains no markup.
    fn check_well_formed(xml: &str) -> Vec<String> {
        let mut stack: Vec<String> = Vec::new();
        let mut seen = Vec::new();
        let mut roots = 0;
        let mut rest = xml;
        while let Some(start) = rest.find('<') {
            let text = &rest[..start];
            assert!(!text.contains('>'), "stray `>` in text {text:?}");
            let end = rest[start..].find('>').expect("unterminated tag") + start;
            let tag = &rest[start + 1..end];
            rest = &rest[end + 1..];
            if tag.starts_with('?') {
                assert!(tag.ends_with('?'));
                continue;
            }
            if let Some(name) = tag.strip_prefix('/') {
                let open = stack.pop().expect("closing tag without opening tag");
                assert_eq!(open, name.trim(), "mismatched closing tag");
                continue;
            }
            let self_closing = tag.ends_with('/');
            let body = tag.trim_end_matches('/');
            let name = body.split_whitespace().next().unwrap().to_string();
            // attributes: key="value" pairs, quotes balanced, no raw '<' or '&' inside
            assert_eq!(
                body.matches('"').count() % 2,
                0,
                "unbalanced quotes in <{tag}>"
            );
            assert_eq!(
                body.matches("=\"").count(),
                body.matches('"').count() / 2,
                "bad attributes in <{tag}>"
            );
            if stack.is_empty() {
                roots += 1;
            }
            seen.push(name.clone());
            if !self_closing {
                stack.push(name);
            }
        }
        assert!(rest.trim().is_empty());
        assert!(stack.is_empty(), "unclosed elements {stack:?}");
        assert_eq!(roots, 1);
        seen
    }

    /// Text content of the `DataArray` with the given `Name`, as numbers.
    fn array_values(xml: &str, name: &str) -> Vec<f64> {
        let key = format!("Name=\"{name}\"");
        let at = xml.find(&key).unwrap_or_else(|| panic!("no array {name}"));
        let open_end = xml[at..].find('>').unwrap() + at + 1;
        let close = xml[open_end..].find("</DataArray>").unwrap() + open_end;
        xml[open_end..close]
            .split_whitespace()
            .map(|t| t.parse().unwrap())
            .collect()
    }

    #[test]
    fn writes_2x2_mesh_and_reads_back() {
        let dir = temp_dir("2x2");
        let (points, cells) = mesh_2x2();
        let p: Vec<f64> = points.iter().map(|x| x[0] + 10.0 * x[1]).collect();
        let u: Vec<[f64; 2]> = points.iter().map(|x| [x[1], -x[0] * 1e-20]).collect();
        let level = [0.0, 1.0, 2.0, 3.0];
        let mesh = VtuMesh {
            points: &points,
            cells: &cells,
        };
        let path = dir.join("mesh.vtu");
        write_vtu(
            &path,
            &mesh,
            &[
                ("p", DataArray::Scalar(&p)),
                ("velocity <u>", DataArray::Vector2(&u)),
            ],
            &[("level", DataArray::Scalar(&level))],
        )
        .unwrap();
        let xml = std::fs::read_to_string(&path).unwrap();
        let tags = check_well_formed(&xml);
        assert_eq!(tags.iter().filter(|t| *t == "DataArray").count(), 3 + 1 + 3);
        assert_eq!(tags.iter().filter(|t| *t == "Piece").count(), 1);
        assert!(xml.contains("<VTKFile type=\"UnstructuredGrid\""));
        assert!(xml.contains("NumberOfPoints=\"9\" NumberOfCells=\"4\""));
        assert!(xml.contains("<PointData Scalars=\"p\" Vectors=\"velocity &lt;u&gt;\">"));
        assert!(xml.contains("<CellData Scalars=\"level\">"));

        let pts = array_values(&xml, "Points");
        assert_eq!(pts.len(), 27);
        assert_eq!(&pts[12..15], &[0.5, 0.5, 0.0]);
        let conn = array_values(&xml, "connectivity");
        assert_eq!(conn.len(), 16);
        assert_eq!(
            &conn[..4],
            &[0.0, 1.0, 4.0, 3.0],
            "counter-clockwise VTK order"
        );
        assert_eq!(array_values(&xml, "offsets"), vec![4.0, 8.0, 12.0, 16.0]);
        assert_eq!(array_values(&xml, "types"), vec![9.0; 4]);
        assert_eq!(array_values(&xml, "p"), p);
        let uv = array_values(&xml, "velocity &lt;u&gt;");
        assert_eq!(uv.len(), 27);
        assert_eq!(uv[7], -1e-20, "exact round trip of tiny values");
        assert_eq!(array_values(&xml, "level"), level.to_vec());

        // The quads written in VTK order are counter-clockwise (positive signed area).
        for c in conn.chunks(4) {
            let q: Vec<[f64; 2]> = c.iter().map(|&i| points[i as usize]).collect();
            let area: f64 = (0..4)
                .map(|k| {
                    let (a, b) = (q[k], q[(k + 1) % 4]);
                    a[0] * b[1] - b[0] * a[1]
                })
                .sum::<f64>()
                / 2.0;
            assert!((area - 0.25).abs() < 1e-14);
        }
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn rejects_bad_input_without_writing() {
        let dir = temp_dir("bad");
        let (points, cells) = mesh_2x2();
        let mesh = VtuMesh {
            points: &points,
            cells: &cells,
        };
        let path = dir.join("bad.vtu");
        let short = [1.0; 8];
        let e = write_vtu(
            &path,
            &mesh,
            &[("pressure", DataArray::Scalar(&short))],
            &[],
        )
        .unwrap_err();
        assert!(
            matches!(&e, Error::Output(m) if m.contains("`pressure`") && m.contains("8 entries")),
            "{e}"
        );
        let mut nan = [0.0; 4];
        nan[2] = f64::NAN;
        let e =
            write_vtu(&path, &mesh, &[], &[("indicator", DataArray::Scalar(&nan))]).unwrap_err();
        assert!(
            matches!(&e, Error::Output(m) if m.contains("`indicator`") && m.contains("cell 2")),
            "{e}"
        );
        let inf = vec![[0.0, f64::INFINITY]; 9];
        let e = write_vtu(&path, &mesh, &[("u", DataArray::Vector2(&inf))], &[]).unwrap_err();
        assert!(matches!(&e, Error::Output(m) if m.contains("`u`")), "{e}");
        let ok = [0.0; 9];
        let e = write_vtu(
            &path,
            &mesh,
            &[("a", DataArray::Scalar(&ok)), ("a", DataArray::Scalar(&ok))],
            &[],
        )
        .unwrap_err();
        assert!(matches!(&e, Error::Output(m) if m.contains("twice")), "{e}");
        let bad_cells = [[0, 1, 3, 9]];
        let e = write_vtu(
            &path,
            &VtuMesh {
                points: &points,
                cells: &bad_cells,
            },
            &[],
            &[],
        )
        .unwrap_err();
        assert!(
            matches!(&e, Error::Output(m) if m.contains("connectivity") && m.contains("point 9")),
            "{e}"
        );
        let mut bad_points = points.clone();
        bad_points[4][1] = f64::NAN;
        let e = write_vtu(
            &path,
            &VtuMesh {
                points: &bad_points,
                cells: &cells,
            },
            &[],
            &[],
        )
        .unwrap_err();
        assert!(
            matches!(&e, Error::Output(m) if m.contains("Points")),
            "{e}"
        );
        assert!(!path.exists(), "nothing written on invalid input");
        // unwritable path
        let e = write_vtu(&dir.join("no/such/dir.vtu"), &mesh, &[], &[]).unwrap_err();
        assert!(matches!(e, Error::Io { .. }));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn writes_pvd_collection() {
        let dir = temp_dir("pvd");
        let path = dir.join("run.pvd");
        let entries = vec![
            (0.0, "s_0000.vtu".to_string()),
            (0.125, "s_0001.vtu".to_string()),
        ];
        write_pvd(&path, &entries).unwrap();
        let xml = std::fs::read_to_string(&path).unwrap();
        let tags = check_well_formed(&xml);
        assert_eq!(tags.iter().filter(|t| *t == "DataSet").count(), 2);
        assert!(xml.contains("type=\"Collection\""));
        assert!(xml.contains("timestep=\"0.125\" group=\"\" part=\"0\" file=\"s_0001.vtu\""));
        let e = write_pvd(&path, &[(f64::NAN, "x.vtu".into())]).unwrap_err();
        assert!(matches!(e, Error::Output(_)));
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn float_format_round_trips() {
        for x in [
            0.0,
            -0.0,
            1.0,
            -2.5,
            1e-300,
            3.0e300,
            0.1 + 0.2,
            1e-5,
            123456.789,
            f64::MIN_POSITIVE,
        ] {
            let s = fmt_f64(x);
            assert_eq!(s.parse::<f64>().unwrap(), x, "{s}");
        }
        assert_eq!(fmt_f64(1e-20), "1e-20");
        assert_eq!(fmt_f64(0.25), "0.25");
    }
}
