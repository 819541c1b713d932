//! The metadata files written beside the data: the task table and the episode rows.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::{ListBuilder, StringBuilder};
use arrow_array::{ArrayRef, Int64Array, RecordBatch, StringArray};
use arrow_schema::{DataType, Field, Schema, SchemaRef};
use serde_json::json;

use super::stats;
use super::write::{OpenFile, encode, properties, stats_features};
use super::{Layout, LerobotOptions, STAT_NAMES, chunk_file, chunk_path};
use crate::export::dataset::{ExportError, FeatureStats, Provenance};

/// Episode metadata rows buffered before they are written as one row group.
const META_ROWS_PER_GROUP: usize = 256;

/// `meta/tasks.parquet` as pandas writes a frame indexed by `task`: the `task_index` column,
/// then the index as a column, and the `pandas` schema metadata that makes
/// `pd.read_parquet` restore the index (LeRobot looks tasks up with `tasks.loc[text]`).
pub(super) fn write_tasks(path: &Path, tasks: &[String]) -> Result<(), ExportError> {
    let pandas = json!({
        "index_columns": ["task"],
        "column_indexes": [{
            "name": null,
            "field_name": null,
            "pandas_type": "unicode",
            "numpy_type": "object",
            "metadata": {"encoding": "UTF-8"},
        }],
        "columns": [
            {
                "name": "task_index",
                "field_name": "task_index",
                "pandas_type": "int64",
                "numpy_type": "int64",
                "metadata": null,
            },
            {
                "name": "task",
                "field_name": "task",
                "pandas_type": "unicode",
                "numpy_type": "object",
                "metadata": null,
            },
        ],
        "attributes": {},
        "creator": {"library": "vlamotor", "version": env!("CARGO_PKG_VERSION")},
        // The layout above is pandas 2's (strings as `object`); readers do not check this.
        "pandas_version": "2.2.3",
    });
    let schema = Arc::new(Schema::new_with_metadata(
        vec![
            Field::new("task_index", DataType::Int64, true),
            Field::new("task", DataType::Utf8, true),
        ],
        HashMap::from([("pandas".to_string(), pandas.to_string())]),
    ));
    let batch = RecordBatch::try_new(
        schema.clone(),
        vec![
            Arc::new(Int64Array::from_iter_values(0..tasks.len() as i64)),
            Arc::new(StringArray::from_iter_values(tasks)),
        ],
    )
    .map_err(|e| encode(path, e))?;
    let mut open = OpenFile::create(path.to_path_buf(), 0, 0, schema, properties(&[]))?;
    open.write(&batch)?;
    open.close()
}

/// One row of the episode metadata.
pub(super) struct MetaRow {
    pub(super) episode_index: i64,
    pub(super) task: String,
    pub(super) length: i64,
    pub(super) data_chunk: i64,
    pub(super) data_file: i64,
    pub(super) from: i64,
    pub(super) to: i64,
    /// In [`stats_features`] order.
    pub(super) stats: Vec<Option<FeatureStats>>,
    pub(super) meta_chunk: i64,
    pub(super) meta_file: i64,
    pub(super) provenance: Provenance,
}

/// The episode metadata files, rolled like the data files.
pub(super) struct MetaFiles {
    dir: PathBuf,
    schema: SchemaRef,
    features: Vec<(String, bool)>,
    limit: u64,
    chunks_size: usize,
    open: Option<OpenFile>,
    files: usize,
    rows: Vec<MetaRow>,
}

impl MetaFiles {
    pub(super) fn new(dir: &Path, layout: &Layout, options: &LerobotOptions) -> MetaFiles {
        let features = stats_features(layout);
        let int = |name: &str| Field::new(name, DataType::Int64, true);
        let text = |name: &str| Field::new(name, DataType::Utf8, true);
        let mut fields = vec![
            int("episode_index"),
            Field::new(
                "tasks",
                DataType::List(Arc::new(Field::new_list_field(DataType::Utf8, true))),
                true,
            ),
            int("length"),
            int("data/chunk_index"),
            int("data/file_index"),
            int("dataset_from_index"),
            int("dataset_to_index"),
        ];
        for (key, image) in &features {
            for name in STAT_NAMES {
                fields.push(Field::new(
                    format!("stats/{key}/{name}"),
                    stats::column_type(name, *image),
                    true,
                ));
            }
        }
        fields.extend([
            int("meta/episodes/chunk_index"),
            int("meta/episodes/file_index"),
            text("provenance/kind"),
            text("provenance/case_id"),
            text("provenance/scene_digest"),
            text("provenance/policy"),
            text("provenance/planner"),
            int("provenance/attempt"),
            text("provenance/origin"),
        ]);
        MetaFiles {
            dir: dir.to_path_buf(),
            schema: Arc::new(Schema::new(fields)),
            features,
            limit: options.file_size_limit,
            chunks_size: options.chunks_size,
            open: None,
            files: 0,
            rows: Vec::new(),
        }
    }

    /// Add a row, pointing it at the file it will be written to.
    pub(super) fn push(&mut self, mut row: MetaRow) -> Result<(), ExportError> {
        if self.rows.is_empty() {
            if let Some(open) = &self.open
                && open.size() >= self.limit
                && let Some(full) = self.open.take()
            {
                full.close()?;
            }
            if self.open.is_none() {
                let (chunk, file) = chunk_file(self.files, self.chunks_size);
                let path = chunk_path(&self.dir, "meta/episodes", chunk, file);
                self.open = Some(OpenFile::create(
                    path,
                    chunk,
                    file,
                    self.schema.clone(),
                    properties(&[]),
                )?);
                self.files += 1;
            }
        }
        if let Some(open) = &self.open {
            row.meta_chunk = open.chunk as i64;
            row.meta_file = open.file as i64;
        }
        self.rows.push(row);
        if self.rows.len() >= META_ROWS_PER_GROUP {
            self.write_rows()?;
        }
        Ok(())
    }

    fn write_rows(&mut self) -> Result<(), ExportError> {
        let (Some(open), false) = (&mut self.open, self.rows.is_empty()) else {
            return Ok(());
        };
        let rows = std::mem::take(&mut self.rows);
        let ints = |f: fn(&MetaRow) -> i64| -> ArrayRef {
            Arc::new(Int64Array::from_iter_values(rows.iter().map(f)))
        };
        let texts = |f: fn(&Provenance) -> Option<&str>| -> ArrayRef {
            Arc::new(StringArray::from_iter(
                rows.iter().map(|r| f(&r.provenance)),
            ))
        };
        let mut tasks = ListBuilder::new(StringBuilder::new());
        for row in &rows {
            tasks.values().append_value(&row.task);
            tasks.append(true);
        }
        let mut columns: Vec<ArrayRef> = vec![
            ints(|r| r.episode_index),
            Arc::new(tasks.finish()),
            ints(|r| r.length),
            ints(|r| r.data_chunk),
            ints(|r| r.data_file),
            ints(|r| r.from),
            ints(|r| r.to),
        ];
        for (f, (_, image)) in self.features.iter().enumerate() {
            for name in STAT_NAMES {
                columns.push(stats::column(
                    name,
                    *image,
                    rows.iter().map(|r| r.stats.get(f).and_then(Option::as_ref)),
                ));
            }
        }
        columns.extend([
            ints(|r| r.meta_chunk),
            ints(|r| r.meta_file),
            texts(|p| Some(&p.kind)),
            texts(|p| Some(&p.case_id)),
            texts(|p| Some(&p.scene_digest)),
            texts(|p| p.policy.as_deref()),
            texts(|p| p.planner.as_deref()),
            Arc::new(Int64Array::from_iter(
                rows.iter().map(|r| r.provenance.attempt.map(i64::from)),
            )),
            texts(|p| p.origin.as_deref()),
        ]);
        let batch = RecordBatch::try_new(self.schema.clone(), columns)
            .map_err(|e| encode(&open.path, e))?;
        open.write(&batch)?;
        open.flush()
    }

    pub(super) fn finish(mut self) -> Result<(), ExportError> {
        self.write_rows()?;
        match self.open.take() {
            Some(open) => open.close(),
            None => Ok(()),
        }
    }
}
