//! The dataset's parquet files through arrow record batches: writing them with the schema HF
//! `datasets` gives lerobot's features (a `Sequence(Value("float32"), length=N)` is a
//! `fixed_size_list<element: float>[N]`, list children are named `element`, snappy pages, the
//! `huggingface` features in the file's metadata, pandas' index metadata in `tasks.parquet`), and
//! reading any v3 dataset's columns back.

use std::fs::File;
use std::path::Path;
use std::sync::Arc;

use arrow_array::builder::{Float64Builder, Int64Builder, ListBuilder, StringBuilder};
use arrow_array::cast::AsArray;
use arrow_array::types::{Float32Type, Float64Type, Int32Type, Int64Type};
use arrow_array::{
    Array, ArrayRef, FixedSizeListArray, Float32Array, Int64Array, LargeStringArray, RecordBatch,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::Compression;
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;
use serde_json::{Value, json};

use super::LeRobotError;
use super::info::Features;

/// A list's child, as pyarrow names it.
pub fn element(dtype: DataType) -> Arc<Field> {
    Arc::new(Field::new("element", dtype, true))
}

/// Rows of N float32 as `fixed_size_list<element: float>[N]`.
pub fn f32_vectors(rows: &[Vec<f32>], n: usize) -> ArrayRef {
    let flat: Vec<f32> = rows.iter().flat_map(|r| r.iter().copied()).collect();
    Arc::new(FixedSizeListArray::new(
        element(DataType::Float32),
        n as i32,
        Arc::new(Float32Array::from(flat)),
        None,
    ))
}

/// An int64 column.
pub fn i64s(v: impl IntoIterator<Item = i64>) -> ArrayRef {
    Arc::new(Int64Array::from_iter_values(v))
}

/// A float32 column.
pub fn f32s(v: impl IntoIterator<Item = f32>) -> ArrayRef {
    Arc::new(Float32Array::from_iter_values(v))
}

/// A float64 column.
pub fn f64s(v: impl IntoIterator<Item = f64>) -> ArrayRef {
    let mut b = Float64Builder::new();
    for x in v {
        b.append_value(x);
    }
    Arc::new(b.finish())
}

/// `list<element: string>` rows.
pub fn string_lists(rows: &[Vec<String>]) -> ArrayRef {
    let mut b = ListBuilder::new(StringBuilder::new()).with_field(element(DataType::Utf8));
    for r in rows {
        for s in r {
            b.values().append_value(s);
        }
        b.append(true);
    }
    Arc::new(b.finish())
}

/// `list<element: double>` rows (or `int64` when `int`).
pub fn number_lists(rows: &[Vec<f64>], int: bool) -> ArrayRef {
    if int {
        let mut b = ListBuilder::new(Int64Builder::new()).with_field(element(DataType::Int64));
        for r in rows {
            for v in r {
                b.values().append_value(*v as i64);
            }
            b.append(true);
        }
        Arc::new(b.finish())
    } else {
        let mut b = ListBuilder::new(Float64Builder::new()).with_field(element(DataType::Float64));
        for r in rows {
            for v in r {
                b.values().append_value(*v);
            }
            b.append(true);
        }
        Arc::new(b.finish())
    }
}

/// Per-channel image statistics, `list<list<list<double>>>` of shape (C, 1, 1) per row.
pub fn channel_lists(rows: &[Vec<f64>]) -> ArrayRef {
    let inner = ListBuilder::new(Float64Builder::new()).with_field(element(DataType::Float64));
    let inner_type = DataType::List(element(DataType::Float64));
    let middle = ListBuilder::new(inner).with_field(element(inner_type.clone()));
    let middle_type = DataType::List(element(inner_type));
    let mut b = ListBuilder::new(middle).with_field(element(middle_type));
    for r in rows {
        for v in r {
            let m = b.values();
            m.values().values().append_value(*v);
            m.values().append(true);
            m.append(true);
        }
        b.append(true);
    }
    Arc::new(b.finish())
}

/// Writes `columns` as one parquet file (snappy), with `metadata` in the file's key-value
/// metadata.
pub fn write(
    path: &Path,
    columns: Vec<(String, ArrayRef)>,
    metadata: Vec<(String, String)>,
) -> Result<(), LeRobotError> {
    let err = LeRobotError::parquet(path);
    let fields: Vec<Field> = columns
        .iter()
        .map(|(name, a)| Field::new(name, a.data_type().clone(), true))
        .collect();
    // In the arrow schema too: pyarrow takes a file's schema metadata from the arrow schema
    // stored in it.
    let schema = Arc::new(Schema::new_with_metadata(
        fields,
        metadata
            .iter()
            .cloned()
            .collect::<std::collections::HashMap<_, _>>(),
    ));
    let arrays: Vec<ArrayRef> = columns.into_iter().map(|(_, a)| a).collect();
    let batch = RecordBatch::try_new(schema.clone(), arrays).map_err(|e| err(e.to_string()))?;
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(LeRobotError::io(dir))?;
    }
    let file = File::create(path).map_err(LeRobotError::io(path))?;
    let kv = metadata
        .into_iter()
        .map(|(k, v)| KeyValue::new(k, v))
        .collect();
    let props = WriterProperties::builder()
        .set_compression(Compression::SNAPPY)
        .set_key_value_metadata(Some(kv))
        .build();
    let err = LeRobotError::parquet(path);
    let mut w = ArrowWriter::try_new(file, schema, Some(props)).map_err(|e| err(e.to_string()))?;
    let err = LeRobotError::parquet(path);
    w.write(&batch).map_err(|e| err(e.to_string()))?;
    let err = LeRobotError::parquet(path);
    w.close().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// The `huggingface` metadata HF `datasets` (4.x) stores with a table of these `features`
/// (the non-video ones, as lerobot's `get_hf_features_from_features` maps them).
pub fn hf_metadata(features: &Features) -> (String, String) {
    let mut map = serde_json::Map::new();
    for (key, f) in &features.0 {
        if f.dtype == "video" || f.dtype == "image" {
            continue;
        }
        let value = json!({"dtype": f.dtype, "_type": "Value"});
        let v = if f.shape == [1] {
            value
        } else {
            json!({"feature": value, "length": f.shape[0], "_type": "List"})
        };
        map.insert(key.clone(), v);
    }
    let meta = json!({"info": {"features": Value::Object(map)}});
    ("huggingface".to_owned(), meta.to_string())
}

/// `meta/tasks.parquet` as pandas writes a frame indexed by the task string: `task_index` and
/// `__index_level_0__`, with pandas' metadata so `pd.read_parquet` restores the index.
pub fn write_tasks(path: &Path, tasks: &[String]) -> Result<(), LeRobotError> {
    let index: ArrayRef = Arc::new(LargeStringArray::from_iter_values(tasks));
    let pandas = json!({
        "index_columns": ["__index_level_0__"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode",
            "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
                "numpy_type": "int64", "metadata": null},
            {"name": null, "field_name": "__index_level_0__", "pandas_type": "unicode",
                "numpy_type": "object", "metadata": null}
        ],
        "attributes": {},
        "creator": {"library": "flowrt", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.3"
    });
    write(
        path,
        vec![
            ("task_index".into(), i64s(0..tasks.len() as i64)),
            ("__index_level_0__".into(), index),
        ],
        vec![("pandas".into(), pandas.to_string())],
    )
}

/// A parquet file read whole.
pub struct Table {
    pub path: std::path::PathBuf,
    pub schema: Arc<Schema>,
    pub batches: Vec<RecordBatch>,
    /// The file's key-value metadata.
    pub metadata: Vec<(String, String)>,
}

impl Table {
    /// Reads `path`.
    pub fn read(path: &Path) -> Result<Self, LeRobotError> {
        let err = LeRobotError::parquet(path);
        let file = File::open(path).map_err(LeRobotError::io(path))?;
        let builder =
            ParquetRecordBatchReaderBuilder::try_new(file).map_err(|e| err(e.to_string()))?;
        let metadata = builder
            .metadata()
            .file_metadata()
            .key_value_metadata()
            .map(|kv| {
                kv.iter()
                    .map(|k| (k.key.clone(), k.value.clone().unwrap_or_default()))
                    .collect()
            })
            .unwrap_or_default();
        let schema = builder.schema().clone();
        let reader = builder.build().map_err(|e| LeRobotError::Parquet {
            path: path.to_owned(),
            detail: e.to_string(),
        })?;
        let mut batches = Vec::new();
        for b in reader {
            batches.push(b.map_err(|e| LeRobotError::Parquet {
                path: path.to_owned(),
                detail: e.to_string(),
            })?);
        }
        Ok(Self {
            path: path.to_owned(),
            schema,
            batches,
            metadata,
        })
    }

    /// Rows in the file.
    pub fn rows(&self) -> usize {
        self.batches.iter().map(RecordBatch::num_rows).sum()
    }

    fn missing(&self, name: &str) -> LeRobotError {
        let have: Vec<String> = self
            .schema
            .fields()
            .iter()
            .map(|f| format!("{}: {}", f.name(), f.data_type()))
            .collect();
        LeRobotError::Parquet {
            path: self.path.clone(),
            detail: format!("no column {name:?}; it has {}", have.join(", ")),
        }
    }

    fn columns(&self, name: &str) -> Result<Vec<&ArrayRef>, LeRobotError> {
        if self.schema.index_of(name).is_err() {
            return Err(self.missing(name));
        }
        Ok(self
            .batches
            .iter()
            .filter_map(|b| b.column_by_name(name))
            .collect())
    }

    fn bad(&self, name: &str, data_type: &DataType, want: &str) -> LeRobotError {
        LeRobotError::Parquet {
            path: self.path.clone(),
            detail: format!("column {name:?} is {data_type}, not {want}"),
        }
    }

    /// An integer column (any int width) as i64.
    pub fn ints(&self, name: &str) -> Result<Vec<i64>, LeRobotError> {
        let mut out = Vec::new();
        for a in self.columns(name)? {
            match a.data_type() {
                DataType::Int64 => {
                    out.extend(a.as_primitive::<Int64Type>().iter().map(|v| v.unwrap_or(0)))
                }
                DataType::Int32 => out.extend(
                    a.as_primitive::<Int32Type>()
                        .iter()
                        .map(|v| i64::from(v.unwrap_or(0))),
                ),
                t => return Err(self.bad(name, t, "an integer")),
            }
        }
        Ok(out)
    }

    /// A float column (float32 or float64) as f64.
    pub fn floats(&self, name: &str) -> Result<Vec<f64>, LeRobotError> {
        let mut out = Vec::new();
        for a in self.columns(name)? {
            out.extend(float_values(a).ok_or_else(|| self.bad(name, a.data_type(), "a float"))?);
        }
        Ok(out)
    }

    /// A vector column (fixed-size or variable list of float32/float64, or a scalar float) as
    /// rows of f64.
    pub fn vectors(&self, name: &str) -> Result<Vec<Vec<f64>>, LeRobotError> {
        let mut out = Vec::new();
        for a in self.columns(name)? {
            let rows: Option<Vec<Vec<f64>>> = match a.data_type() {
                DataType::FixedSizeList(_, _) => {
                    let l = a.as_fixed_size_list();
                    (0..l.len()).map(|i| float_values(&l.value(i))).collect()
                }
                DataType::List(_) => {
                    let l = a.as_list::<i32>();
                    (0..l.len()).map(|i| float_values(&l.value(i))).collect()
                }
                DataType::LargeList(_) => {
                    let l = a.as_list::<i64>();
                    (0..l.len()).map(|i| float_values(&l.value(i))).collect()
                }
                _ => float_values(a).map(|v| v.into_iter().map(|x| vec![x]).collect()),
            };
            out.extend(rows.ok_or_else(|| self.bad(name, a.data_type(), "a list of floats"))?);
        }
        Ok(out)
    }

    /// A string column (utf8 or large utf8).
    pub fn strings(&self, name: &str) -> Result<Vec<String>, LeRobotError> {
        let mut out = Vec::new();
        for a in self.columns(name)? {
            out.extend(string_values(a).ok_or_else(|| self.bad(name, a.data_type(), "strings"))?);
        }
        Ok(out)
    }

    /// A `list<string>` column.
    pub fn string_lists(&self, name: &str) -> Result<Vec<Vec<String>>, LeRobotError> {
        let mut out = Vec::new();
        for a in self.columns(name)? {
            let rows: Option<Vec<Vec<String>>> = match a.data_type() {
                DataType::List(_) => {
                    let l = a.as_list::<i32>();
                    (0..l.len()).map(|i| string_values(&l.value(i))).collect()
                }
                DataType::LargeList(_) => {
                    let l = a.as_list::<i64>();
                    (0..l.len()).map(|i| string_values(&l.value(i))).collect()
                }
                _ => string_values(a).map(|v| v.into_iter().map(|s| vec![s]).collect()),
            };
            out.extend(rows.ok_or_else(|| self.bad(name, a.data_type(), "a list of strings"))?);
        }
        Ok(out)
    }

    /// Whether the file has column `name`.
    pub fn has(&self, name: &str) -> bool {
        self.schema.index_of(name).is_ok()
    }
}

fn float_values(a: &ArrayRef) -> Option<Vec<f64>> {
    match a.data_type() {
        DataType::Float32 => Some(
            a.as_primitive::<Float32Type>()
                .iter()
                .map(|v| f64::from(v.unwrap_or(f32::NAN)))
                .collect(),
        ),
        DataType::Float64 => Some(
            a.as_primitive::<Float64Type>()
                .iter()
                .map(|v| v.unwrap_or(f64::NAN))
                .collect(),
        ),
        _ => None,
    }
}

fn string_values(a: &ArrayRef) -> Option<Vec<String>> {
    match a.data_type() {
        DataType::Utf8 => Some(
            a.as_string::<i32>()
                .iter()
                .map(|s| s.unwrap_or_default().to_owned())
                .collect(),
        ),
        DataType::LargeUtf8 => Some(
            a.as_string::<i64>()
                .iter()
                .map(|s| s.unwrap_or_default().to_owned())
                .collect(),
        ),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lerobot::info::Feature;

    #[test]
    fn a_data_file_reads_back_with_hfs_schema_and_metadata() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("data/chunk-000/file-000.parquet");
        let rows = vec![vec![1.0f32, 2.0, 3.0], vec![4.0, 5.0, 6.0]];
        let mut features = Features::default();
        features.insert("observation.state", Feature::vector(&["a", "b", "c"]));
        let features = features.with_defaults();
        write(
            &path,
            vec![
                ("observation.state".into(), f32_vectors(&rows, 3)),
                ("timestamp".into(), f32s([0.0, 0.1])),
                ("index".into(), i64s([0, 1])),
            ],
            vec![hf_metadata(&features)],
        )
        .unwrap();
        let t = Table::read(&path).unwrap();
        assert_eq!(t.rows(), 2);
        let state = t.schema.field_with_name("observation.state").unwrap();
        assert_eq!(
            state.data_type(),
            &DataType::FixedSizeList(element(DataType::Float32), 3)
        );
        assert_eq!(
            t.schema.field_with_name("timestamp").unwrap().data_type(),
            &DataType::Float32
        );
        assert_eq!(
            t.vectors("observation.state").unwrap()[1],
            vec![4.0, 5.0, 6.0]
        );
        assert_eq!(t.ints("index").unwrap(), vec![0, 1]);
        let hf = &t
            .metadata
            .iter()
            .find(|(k, _)| k == "huggingface")
            .unwrap()
            .1;
        let hf: Value = serde_json::from_str(hf).unwrap();
        assert_eq!(
            hf["info"]["features"]["observation.state"],
            json!({"feature": {"dtype": "float32", "_type": "Value"}, "length": 3, "_type": "List"})
        );
        assert_eq!(
            hf["info"]["features"]["index"],
            json!({"dtype": "int64", "_type": "Value"})
        );
        let e = t.vectors("action").unwrap_err().to_string();
        assert!(
            e.contains("no column \"action\"") && e.contains("observation.state"),
            "{e}"
        );
    }

    #[test]
    fn tasks_and_nested_stats_columns_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tasks.parquet");
        write_tasks(&path, &["push left".into(), "push right".into()]).unwrap();
        let t = Table::read(&path).unwrap();
        assert_eq!(
            t.strings("__index_level_0__").unwrap(),
            ["push left", "push right"]
        );
        assert_eq!(t.ints("task_index").unwrap(), [0, 1]);
        assert!(t.metadata.iter().any(|(k, _)| k == "pandas"));

        let path = dir.path().join("episodes.parquet");
        write(
            &path,
            vec![
                ("tasks".into(), string_lists(&[vec!["a".into()]])),
                ("stats/x/count".into(), number_lists(&[vec![5.0]], true)),
                (
                    "stats/cam/mean".into(),
                    channel_lists(&[vec![0.1, 0.2, 0.3]]),
                ),
            ],
            Vec::new(),
        )
        .unwrap();
        let t = Table::read(&path).unwrap();
        assert_eq!(t.string_lists("tasks").unwrap(), [vec!["a".to_owned()]]);
        let cam = t
            .schema
            .field_with_name("stats/cam/mean")
            .unwrap()
            .data_type()
            .to_string();
        assert_eq!(cam.matches("List").count(), 3, "{cam}");
    }
}
