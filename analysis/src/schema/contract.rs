//! Reading the column tables of docs/CONTRACT.md, so that tests can hold the code's definitions
//! (and the files the writer produces) to the contract the repository documents.
//!
//! A table's columns are a Markdown table with the header `| name | type | nullable | meaning |`
//! under a heading that names the table in backticks (`` ### `runs` ``). Names are in
//! backticks; types are spelled `utf8`, `int64`, `uint64`, `float64`, `bool`; nullable is `yes`
//! or `no`. In `runs`, the row whose type is `as swept` stands for the swept columns.

use arrow_schema::{DataType, Field, Schema};

use super::{Table, runs};

/// One row of a contract column table.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ContractColumn {
    /// A named column.
    Fixed {
        /// Column name.
        name: String,
        /// Type as the contract spells it (`utf8`, `float64`, …).
        type_name: String,
        /// May hold nulls.
        nullable: bool,
    },
    /// The place of the swept columns (`runs` only).
    Swept,
}

/// The contract's spelling of an Arrow type, for the types the dataset uses.
pub fn type_name(t: &DataType) -> Option<&'static str> {
    Some(match t {
        DataType::Utf8 => "utf8",
        DataType::Int64 => "int64",
        DataType::UInt64 => "uint64",
        DataType::Float64 => "float64",
        DataType::Boolean => "bool",
        _ => return None,
    })
}

fn data_type(name: &str) -> Option<DataType> {
    Some(match name {
        "utf8" => DataType::Utf8,
        "int64" => DataType::Int64,
        "uint64" => DataType::UInt64,
        "float64" => DataType::Float64,
        "bool" => DataType::Boolean,
        _ => return None,
    })
}

/// The cells of a table row; `\|` is a literal bar inside a cell.
fn cells(line: &str) -> Vec<String> {
    let t = line.trim();
    let t = t.strip_prefix('|').unwrap_or(t);
    let t = t.strip_suffix('|').unwrap_or(t);
    let (mut out, mut cell) = (Vec::new(), String::new());
    let mut chars = t.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '\\' if chars.peek() == Some(&'|') => {
                cell.push('|');
                chars.next();
            }
            '|' => out.push(std::mem::take(&mut cell)),
            c => cell.push(c),
        }
    }
    out.push(cell);
    out.into_iter().map(|c| c.trim().to_string()).collect()
}

/// Every column table of the contract document `md`, in document order.
pub fn tables(md: &str) -> Result<Vec<(Table, Vec<ContractColumn>)>, String> {
    let mut out: Vec<(Table, Vec<ContractColumn>)> = Vec::new();
    let mut heading: Option<Table> = None;
    let mut open = false;
    for (n, line) in md.lines().enumerate() {
        let at = |m: String| format!("CONTRACT.md line {}: {m}", n + 1);
        let l = line.trim();
        if l.starts_with('#') {
            heading = l.split('`').skip(1).step_by(2).find_map(Table::from_name);
            open = false;
            continue;
        }
        if !l.starts_with('|') {
            open = false;
            continue;
        }
        let c = cells(l);
        if c.first().map(String::as_str) == Some("name") {
            if c != ["name", "type", "nullable", "meaning"] {
                return Err(at(format!("a column table's header is {c:?}")));
            }
            let table =
                heading.ok_or_else(|| at("a column table under no table heading".into()))?;
            if out.iter().any(|(t, _)| *t == table) {
                return Err(at(format!(
                    "a second column table for `{}`",
                    table.dir_name()
                )));
            }
            out.push((table, Vec::new()));
            open = true;
            continue;
        }
        if !open || c.iter().all(|x| x.chars().all(|ch| ch == '-' || ch == ':')) {
            continue;
        }
        if c.len() != 4 {
            return Err(at(format!("{} cells, want 4", c.len())));
        }
        let col = if c[1] == "as swept" {
            ContractColumn::Swept
        } else {
            let name = c[0]
                .strip_prefix('`')
                .and_then(|x| x.strip_suffix('`'))
                .ok_or_else(|| at(format!("column name {:?} is not in backticks", c[0])))?;
            let nullable = match c[2].as_str() {
                "yes" => true,
                "no" => false,
                x => return Err(at(format!("nullable is {x:?}, want yes or no"))),
            };
            ContractColumn::Fixed {
                name: name.to_string(),
                type_name: c[1].clone(),
                nullable,
            }
        };
        if let Some((_, cols)) = out.last_mut() {
            cols.push(col);
        }
    }
    Ok(out)
}

/// The Arrow schema that the contract document `md` gives `table`, the swept columns of `runs`
/// (`swept`: dotted key, type) put where the contract places them.
pub fn schema(md: &str, table: Table, swept: &[(String, DataType)]) -> Result<Schema, String> {
    let all = tables(md)?;
    let (_, cols) = all
        .iter()
        .find(|(t, _)| *t == table)
        .ok_or_else(|| format!("CONTRACT.md has no column table for `{}`", table.dir_name()))?;
    let mut fields: Vec<Field> = Vec::new();
    for c in cols {
        match c {
            ContractColumn::Swept if table == Table::Runs => {
                fields.extend(swept.iter().map(|(k, t)| runs::swept_field(k, t.clone())))
            }
            ContractColumn::Swept => {
                return Err(format!("`{}` has swept columns", table.dir_name()));
            }
            ContractColumn::Fixed {
                name,
                type_name,
                nullable,
            } => {
                let t = data_type(type_name)
                    .ok_or_else(|| format!("`{name}` has an unknown type `{type_name}`"))?;
                fields.push(Field::new(name, t, *nullable));
            }
        }
    }
    Ok(Schema::new(fields))
}
