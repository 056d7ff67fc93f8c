//! The tables of a result dataset (docs/CONTRACT.md "Output dataset"), each column defined
//! once: its name, Arrow type, nullability and meaning. The `experiments` writer builds its Arrow
//! schemas from these definitions and its reader, like this crate's loaders, names the columns
//! through them; a test holds docs/CONTRACT.md's column tables ([`contract`]) to the same
//! definitions.
//!
//! The definitions live in `analysis` because both sides need them and `experiments` already
//! depends on `analysis` (the engine has no I/O, so it has no say in file formats).

use arrow_schema::{DataType, Field, Schema};

pub mod contract;
pub mod events;
pub mod measurements;
pub mod runs;
pub mod segments;
pub mod series;
pub mod tracks;

/// One column of a dataset table.
#[derive(Clone, Debug, PartialEq)]
pub struct Column {
    /// The column name (also the field name in every Parquet file).
    pub name: &'static str,
    /// Its Arrow type.
    pub data_type: DataType,
    /// Whether it may hold nulls (it is present in every file either way).
    pub nullable: bool,
    /// What it holds, with its unit.
    pub doc: &'static str,
}

impl Column {
    /// The Arrow field of this column.
    pub fn field(&self) -> Field {
        Field::new(self.name, self.data_type.clone(), self.nullable)
    }
}

/// Defines a table's columns: one `pub const` [`Column`] per entry (its rustdoc is the
/// column's `doc`) and a `pub const` slice of them in file order.
macro_rules! columns {
    (@nullable required) => { false };
    (@nullable nullable) => { true };
    (
        $(#[$list_meta:meta])*
        $list:ident = [
            $( $id:ident: $name:literal, $ty:ident, $null:ident => $doc:literal; )*
        ]
    ) => {
        $(
            #[doc = concat!("`", $name, "`: ", $doc)]
            pub const $id: $crate::schema::Column = $crate::schema::Column {
                name: $name,
                data_type: arrow_schema::DataType::$ty,
                nullable: $crate::schema::columns!(@nullable $null),
                doc: $doc,
            };
        )*
        $(#[$list_meta])*
        pub const $list: &[$crate::schema::Column] = &[$($id),*];
    };
}
pub(crate) use columns;

/// The tables of a dataset, each in its own sub-directory of the dataset directory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Table {
    /// `DIR/runs/`: one row per run.
    Runs,
    /// `DIR/segments/`: one row per (run, course segment).
    Segments,
    /// `DIR/measurements/`: one row per sensor measurement (characterisation scenarios).
    Measurements,
    /// `DIR/series/`: decimated time series per (run, uav).
    Series,
    /// `DIR/tracks/`: a traced run's neighbour estimates per (time, uav, designed neighbour).
    Tracks,
    /// `DIR/events/`: a traced run's events.
    Events,
}

impl Table {
    /// Every table.
    pub const ALL: [Table; 6] = [
        Table::Runs,
        Table::Segments,
        Table::Measurements,
        Table::Series,
        Table::Tracks,
        Table::Events,
    ];

    /// The sub-directory name (also the table's name).
    pub fn dir_name(self) -> &'static str {
        match self {
            Table::Runs => "runs",
            Table::Segments => "segments",
            Table::Measurements => "measurements",
            Table::Series => "series",
            Table::Tracks => "tracks",
            Table::Events => "events",
        }
    }

    /// The table named `name`, if any.
    pub fn from_name(name: &str) -> Option<Table> {
        Table::ALL.into_iter().find(|t| t.dir_name() == name)
    }

    /// The fixed columns, in file order (for `runs`, the swept columns go between
    /// [`runs::HEAD`] and [`runs::RESULT`]).
    pub fn fixed_columns(self) -> impl Iterator<Item = &'static Column> {
        let (a, b): (&'static [Column], &'static [Column]) = match self {
            Table::Runs => (runs::HEAD, runs::RESULT),
            Table::Segments => (segments::COLUMNS, &[]),
            Table::Measurements => (measurements::COLUMNS, &[]),
            Table::Series => (series::COLUMNS, &[]),
            Table::Tracks => (tracks::COLUMNS, &[]),
            Table::Events => (events::COLUMNS, &[]),
        };
        a.iter().chain(b)
    }

    /// The Arrow fields of the table in file order. `swept` (dotted key, type) are the swept
    /// columns of `runs`, each non-nullable and named by its key; other tables have none.
    ///
    /// # Panics
    /// When `swept` is not empty for a table other than `runs` (a caller's bug).
    pub fn fields(self, swept: &[(String, DataType)]) -> Vec<Field> {
        assert!(
            swept.is_empty() || self == Table::Runs,
            "only the runs table has swept columns"
        );
        let mut out: Vec<Field> = Vec::new();
        match self {
            Table::Runs => {
                out.extend(runs::HEAD.iter().map(Column::field));
                out.extend(swept.iter().map(|(k, t)| runs::swept_field(k, t.clone())));
                out.extend(runs::RESULT.iter().map(Column::field));
            }
            t => out.extend(t.fixed_columns().map(Column::field)),
        }
        out
    }

    /// The Arrow schema of the table (no schema metadata), with `swept` as in
    /// [`fields`](Self::fields).
    pub fn schema(self, swept: &[(String, DataType)]) -> Schema {
        Schema::new(self.fields(swept))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// docs/CONTRACT.md, the contract the definitions are held to.
    const CONTRACT: &str =
        include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/CONTRACT.md"));

    fn swept() -> Vec<(String, DataType)> {
        vec![
            ("formation.n_uav".into(), DataType::Int64),
            ("steering.mode".into(), DataType::Utf8),
        ]
    }

    #[test]
    fn definitions_match_the_contract() {
        let tables = contract::tables(CONTRACT).unwrap();
        let named: Vec<Table> = tables.iter().map(|(t, _)| *t).collect();
        assert_eq!(
            named,
            Table::ALL,
            "one column table per dataset table, in order"
        );
        for t in Table::ALL {
            let s = if t == Table::Runs {
                swept()
            } else {
                Vec::new()
            };
            assert_eq!(
                contract::schema(CONTRACT, t, &s).unwrap(),
                t.schema(&s),
                "{t:?}: docs/CONTRACT.md and analysis::schema differ"
            );
        }
        // The swept columns sit between the identity and the results of a run.
        let runs = Table::Runs.schema(&swept());
        assert_eq!(runs.field(runs::HEAD.len()).name(), "formation.n_uav");
        assert_eq!(runs.field(runs::HEAD.len() + 2).name(), runs::M1_MAX_M.name);
    }

    #[test]
    fn every_column_is_documented_typed_and_unique() {
        for t in Table::ALL {
            let cols: Vec<&Column> = t.fixed_columns().collect();
            assert_eq!(
                cols[0].field(),
                runs::RUN_ID.field(),
                "{t:?} keys by run_id"
            );
            for (i, c) in cols.iter().enumerate() {
                assert!(!c.doc.is_empty(), "{}", c.name);
                assert!(contract::type_name(&c.data_type).is_some(), "{}", c.name);
                assert!(
                    cols[..i].iter().all(|d| d.name != c.name),
                    "{t:?}: `{}` twice",
                    c.name
                );
            }
        }
        assert!(runs::is_fixed("m1_mean_m") && !runs::is_fixed("formation.n_uav"));
    }

    #[test]
    fn contract_rows_are_checked() {
        let md = "### `segments`\n\n| name | type | nullable | meaning |\n|---|---|---|---|\n\
                  | `run_id` | utf8 | no | a \\| b |\n| run | utf8 | no | x |\n";
        assert!(contract::tables(md).unwrap_err().contains("backticks"));
        let md = "### `segments`\n\n| name | type | nullable | meaning |\n|---|---|---|---|\n\
                  | `run_id` | utf8 | no | a \\| b |\n";
        let s = contract::schema(md, Table::Segments, &[]).unwrap();
        assert_eq!(s.fields().len(), 1);
        assert!(contract::schema(md, Table::Runs, &[]).is_err());
    }
}
