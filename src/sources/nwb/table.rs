//! DynamicTables (hdmf-common) as pynwb writes them: an `id` column (ElementIdentifiers),
//! one VectorData per column in `colnames` order, a VectorIndex `<col>_index` after each
//! ragged column, DynamicTableRegion columns with their `table` reference.

use hdf5_metno::Group;

use super::h5::{H5File, H5Result};
use super::layout::uuid4;

/// The values of one column, one per row (ragged columns: one list per row).
#[derive(Debug, Clone, PartialEq)]
pub enum ColumnData {
    /// Floating point values (NaN where a value is unknown).
    F64(Vec<f64>),
    /// Integers.
    I64(Vec<i64>),
    /// Booleans (HDF5 enum FALSE/TRUE, as h5py stores `bool`).
    Bool(Vec<bool>),
    /// Text.
    Text(Vec<String>),
    /// A list of texts per row (a ragged column: VectorData plus VectorIndex).
    TextList(Vec<Vec<String>>),
    /// Row indices into another table (DynamicTableRegion), with that table's path.
    Region {
        /// Absolute path of the table referred to.
        table: String,
        /// Row index per row.
        rows: Vec<i64>,
    },
    /// Lists of row indices into another table per row (a ragged DynamicTableRegion).
    RegionList {
        /// Absolute path of the table referred to.
        table: String,
        /// Row indices per row.
        rows: Vec<Vec<i64>>,
    },
    /// Object references (absolute paths of the objects) per row.
    Refs(Vec<String>),
    /// Slices of TimeSeries per row: (first sample, samples, TimeSeries path)
    /// (`TimeSeriesReferenceVectorData`).
    TimeSeries(Vec<(i32, i32, String)>),
}

impl ColumnData {
    /// Rows the column holds.
    pub fn len(&self) -> usize {
        match self {
            ColumnData::F64(v) => v.len(),
            ColumnData::I64(v) => v.len(),
            ColumnData::Bool(v) => v.len(),
            ColumnData::Text(v) => v.len(),
            ColumnData::TextList(v) => v.len(),
            ColumnData::Region { rows, .. } => rows.len(),
            ColumnData::RegionList { rows, .. } => rows.len(),
            ColumnData::TimeSeries(v) => v.len(),
            ColumnData::Refs(v) => v.len(),
        }
    }

    /// Whether the column has no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One named column with its description.
#[derive(Debug, Clone, PartialEq)]
pub struct Column {
    /// Column name (the dataset's name).
    pub name: String,
    /// What it holds, in which unit.
    pub description: String,
    /// The values.
    pub data: ColumnData,
}

impl Column {
    /// A column.
    pub fn new(name: &str, description: &str, data: ColumnData) -> Column {
        Column {
            name: name.to_string(),
            description: description.to_string(),
            data,
        }
    }
}

/// A table to write: its type, description and columns (all of one length).
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// The group's name.
    pub name: String,
    /// `neurodata_type` and its namespace (`DynamicTable`, `hdmf-common`; the icephys
    /// tables are `core` types).
    pub neurodata_type: (&'static str, &'static str),
    /// The table's description.
    pub description: String,
    /// Columns in order.
    pub columns: Vec<Column>,
}

impl Table {
    /// A plain DynamicTable.
    pub fn dynamic(name: &str, description: &str, columns: Vec<Column>) -> Table {
        Table {
            name: name.to_string(),
            neurodata_type: ("DynamicTable", "hdmf-common"),
            description: description.to_string(),
            columns,
        }
    }

    /// Rows: the length of the first column (0 without columns).
    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, |c| c.data.len())
    }
}

/// Writes `neurodata_type`, `namespace` and a fresh `object_id` on `loc`.
pub fn type_attrs(
    h5: &H5File,
    loc: &hdf5_metno::Location,
    neurodata_type: &str,
    namespace: &str,
) -> H5Result<()> {
    h5.attr_str(loc, "namespace", namespace)?;
    h5.attr_str(loc, "neurodata_type", neurodata_type)?;
    h5.attr_str(loc, "object_id", &uuid4())
}

/// Writes `table` as a group under `parent` (whose absolute path is `parent_path`);
/// `rows` is the row count when the table has no columns. Returns the table's path.
pub fn write_table(
    h5: &H5File,
    parent: &Group,
    parent_path: &str,
    table: &Table,
    rows: usize,
) -> H5Result<String> {
    let path = join(parent_path, &table.name);
    let n = if table.columns.is_empty() {
        rows
    } else {
        table.rows()
    };
    if let Some(c) = table.columns.iter().find(|c| c.data.len() != n) {
        return Err(h5.err(
            &path,
            format!("column {} has {} rows, the table {n}", c.name, c.data.len()),
        ));
    }
    let g = parent
        .create_group(&table.name)
        .map_err(|e| h5.err(&path, format!("cannot create table: {e}")))?;
    let (ty, ns) = table.neurodata_type;
    type_attrs(h5, &g, ty, ns)?;
    h5.attr_str(&g, "description", &table.description)?;
    let names: Vec<&str> = table.columns.iter().map(|c| c.name.as_str()).collect();
    h5.attr_str_array(&g, "colnames", &names)?;
    let ids: Vec<i64> = (0..n as i64).collect();
    let id = h5.dataset_array(&g, "id", &ids)?;
    type_attrs(h5, &id, "ElementIdentifiers", "hdmf-common")?;
    for c in &table.columns {
        write_column(h5, &g, &path, c)?;
    }
    Ok(path)
}

/// Writes one column (and its index, for ragged data) into the table group `g`.
fn write_column(h5: &H5File, g: &Group, table_path: &str, c: &Column) -> H5Result<()> {
    let (data_type, data_ns) = match &c.data {
        ColumnData::Region { .. } | ColumnData::RegionList { .. } => {
            ("DynamicTableRegion", "hdmf-common")
        }
        ColumnData::TimeSeries(_) => ("TimeSeriesReferenceVectorData", "core"),
        _ => ("VectorData", "hdmf-common"),
    };
    let mut index: Option<Vec<u64>> = None;
    let d = match &c.data {
        ColumnData::F64(v) => h5.dataset_array(g, &c.name, v)?,
        ColumnData::I64(v) => h5.dataset_array(g, &c.name, v)?,
        ColumnData::Bool(v) => h5.dataset_array(g, &c.name, v)?,
        ColumnData::Text(v) => h5.dataset_str_array(g, &c.name, v)?,
        ColumnData::TextList(v) => {
            index = Some(ends(v.iter().map(Vec::len)));
            let flat: Vec<String> = v.iter().flatten().cloned().collect();
            h5.dataset_str_array(g, &c.name, &flat)?
        }
        ColumnData::Region { rows, .. } => h5.dataset_array(g, &c.name, rows)?,
        ColumnData::RegionList { rows, .. } => {
            index = Some(ends(rows.iter().map(Vec::len)));
            let flat: Vec<i64> = rows.iter().flatten().copied().collect();
            h5.dataset_array(g, &c.name, &flat)?
        }
        ColumnData::TimeSeries(v) => h5.dataset_ts_refs(g, &c.name, v)?,
        ColumnData::Refs(v) => h5.dataset_refs(g, &c.name, v)?,
    };
    type_attrs(h5, &d, data_type, data_ns)?;
    h5.attr_str(&d, "description", &c.description)?;
    if let ColumnData::Region { table, .. } | ColumnData::RegionList { table, .. } = &c.data {
        h5.attr_ref(&d, "table", table)?;
    }
    if let Some(ends) = index {
        let name = format!("{}_index", c.name);
        let i = h5.dataset_array(g, &name, &ends)?;
        type_attrs(h5, &i, "VectorIndex", "hdmf-common")?;
        h5.attr_str(
            &i,
            "description",
            &format!("Index for VectorData '{}'", c.name),
        )?;
        h5.attr_ref(&i, "target", &join(table_path, &c.name))?;
    }
    Ok(())
}

/// The running end offsets of ragged rows of the given lengths (a VectorIndex).
pub fn ends(lengths: impl Iterator<Item = usize>) -> Vec<u64> {
    let mut total = 0u64;
    lengths
        .map(|n| {
            total += n as u64;
            total
        })
        .collect()
}

/// `parent/name` for absolute paths.
pub fn join(parent: &str, name: &str) -> String {
    if parent.ends_with('/') {
        format!("{parent}{name}")
    } else {
        format!("{parent}/{name}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vector_index_holds_running_ends() {
        assert_eq!(ends([2usize, 0, 3].into_iter()), vec![2, 2, 5]);
        assert_eq!(join("/a", "b"), "/a/b");
        assert_eq!(join("/", "b"), "/b");
    }
}
