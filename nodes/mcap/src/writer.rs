//! Writing recordings. Messages go straight to the file, not into chunks, so what is on
//! disk is always a prefix of a valid recording: a crash, a kill or a full disk leaves a
//! file that reads up to its last complete message. (Chunks would bring compression and an
//! index, at the price of losing the unfinished chunk of an interrupted file and of the CPU
//! to compress at sensor rates; `mcap compress` can do it afterwards.)

use crate::format;
use gradeflow_core::graph::OutputSpec;
use gradeflow_core::graph::spec::shape_to_string;
use gradeflow_core::tensor::TensorHeader;
use mcap::records::{MessageHeader, Metadata};
use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// A write to a recording that failed.
#[derive(Debug, thiserror::Error)]
#[error("recording {}: {message}", path.display())]
pub struct WriteError {
    /// The recording.
    pub path: PathBuf,
    /// What failed, and why.
    pub message: String,
}

/// An MCAP file being written. After the first failed write it refuses every further one
/// and leaves the file as it was, so it never appends past a torn record.
pub struct RecordingWriter {
    path: PathBuf,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    tensor_schema: u16,
    buf: Vec<u8>,
    failed: Option<String>,
    /// Message bytes written so far.
    pub bytes: u64,
    /// Messages written so far.
    pub messages: u64,
}

impl RecordingWriter {
    /// Create the recording at `path` (replacing any file there), with the tensor schema.
    pub fn create(path: &Path) -> Result<RecordingWriter, WriteError> {
        let err = |message: String| WriteError {
            path: path.to_path_buf(),
            message,
        };
        let file = File::create(path).map_err(|e| err(format!("cannot create: {e}")))?;
        let options = mcap::WriteOptions::new()
            .use_chunks(false)
            .profile("")
            .library(concat!("gradeflow-mcap ", env!("CARGO_PKG_VERSION")));
        let mut writer =
            mcap::Writer::with_options(BufWriter::with_capacity(1 << 20, file), options)
                .map_err(|e| err(format!("cannot start: {e}")))?;
        let tensor_schema = writer
            .add_schema(
                format::TENSOR_SCHEMA,
                format::TENSOR_SCHEMA_ENCODING,
                format::TENSOR_SCHEMA_DOC.as_bytes(),
            )
            .map_err(|e| err(format!("cannot write schema: {e}")))?;
        Ok(RecordingWriter {
            path: path.to_path_buf(),
            writer: Some(writer),
            tensor_schema,
            buf: vec![],
            failed: None,
            bytes: 0,
            messages: 0,
        })
    }

    /// The recording's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Why writing stopped, if it did.
    pub fn failed(&self) -> Option<&str> {
        self.failed.as_deref()
    }

    fn with<T>(
        &mut self,
        what: &str,
        f: impl FnOnce(&mut mcap::Writer<BufWriter<File>>) -> mcap::McapResult<T>,
    ) -> Result<T, WriteError> {
        let path = self.path.clone();
        let err = |message: String| WriteError { path, message };
        if let Some(why) = &self.failed {
            return Err(err(format!("not written: writing stopped earlier ({why})")));
        }
        let writer = self.writer.as_mut().expect("present until finished");
        match f(writer) {
            Ok(v) => Ok(v),
            Err(e) => {
                let why = format!("cannot write {what}: {}", cause(&e));
                self.failed = Some(why.clone());
                self.abandon();
                Err(err(why))
            }
        }
    }

    /// Stop writing, without the summary: a record written after a torn one would be
    /// unreadable. What is still buffered continues the file exactly where the failed
    /// write left it, so it is flushed if it can be.
    fn abandon(&mut self) {
        if let Some(w) = self.writer.take() {
            let _ = w.into_inner().into_inner();
        }
    }

    /// The graph file that was recorded, so a replay can rebuild it.
    pub fn attach_graph(&mut self, source: &str) -> Result<(), WriteError> {
        let now = gradeflow_core::tensor::now_ns();
        self.with("the graph attachment", |w| {
            w.attach(&mcap::Attachment {
                log_time: now,
                create_time: now,
                name: format::GRAPH_ATTACHMENT.into(),
                media_type: "application/toml".into(),
                data: source.as_bytes().into(),
            })
        })
    }

    /// A channel for the tensors of graph port `port` (`node/output`).
    pub fn add_tensor_channel(&mut self, port: &str, spec: &OutputSpec) -> Result<u16, WriteError> {
        let metadata = BTreeMap::from([
            ("port".to_string(), port.to_string()),
            ("dtype".to_string(), spec.dtype.name().to_string()),
            ("shape".to_string(), shape_to_string(&spec.shape)),
        ]);
        let schema = self.tensor_schema;
        self.with("a channel", |w| {
            w.add_channel(schema, port, format::TENSOR_MESSAGE_ENCODING, &metadata)
        })
    }

    /// A channel of some other schema (the Foxglove views).
    pub fn add_channel(
        &mut self,
        topic: &str,
        schema: &foxglove::Schema,
        message_encoding: &str,
    ) -> Result<u16, WriteError> {
        self.with("a channel", |w| {
            let id = w.add_schema(&schema.name, &schema.encoding, &schema.data)?;
            w.add_channel(id, topic, message_encoding, &BTreeMap::new())
        })
    }

    /// Write a tensor message, header and payload, on a tensor channel.
    pub fn write_tensor(
        &mut self,
        channel: u16,
        header: &TensorHeader,
        payload: &[u8],
        log_time: u64,
    ) -> Result<(), WriteError> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        format::encode(header, payload, &mut buf);
        let result = self.write(
            channel,
            header.seq as u32,
            log_time,
            header.pub_time_ns,
            &buf,
        );
        self.buf = buf;
        result
    }

    /// Write `data` as a message on `channel`.
    pub fn write(
        &mut self,
        channel: u16,
        sequence: u32,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), WriteError> {
        self.with("a message", |w| {
            w.write_to_known_channel(
                &MessageHeader {
                    channel_id: channel,
                    sequence,
                    log_time,
                    publish_time,
                },
                data,
            )
        })?;
        self.bytes += data.len() as u64;
        self.messages += 1;
        Ok(())
    }

    /// Write the closing metadata, the summary and the footer, and flush to disk.
    pub fn finish(mut self, summary: BTreeMap<String, String>) -> Result<(), WriteError> {
        self.with("the summary metadata", |w| {
            w.write_metadata(&Metadata {
                name: format::SUMMARY_METADATA.into(),
                metadata: summary,
            })
        })?;
        self.with("the summary", |w| w.finish().map(|_| ()))?;
        let writer = self.writer.take().expect("not abandoned");
        let file = writer.into_inner().into_inner().map_err(|e| WriteError {
            path: self.path.clone(),
            message: format!("cannot flush: {}", e.error()),
        })?;
        file.sync_all().map_err(|e| WriteError {
            path: self.path.clone(),
            message: format!("cannot sync: {e}"),
        })
    }
}

/// An MCAP error with its causes: "I/O error" alone does not say that the disk is full.
fn cause(e: &mcap::McapError) -> String {
    let mut out = e.to_string();
    let mut source = std::error::Error::source(e);
    while let Some(s) = source {
        out.push_str(&format!(": {s}"));
        source = s.source();
    }
    out
}

impl Drop for RecordingWriter {
    /// A writer dropped without `finish` (an error on the way out) leaves its file as a
    /// readable prefix rather than guessing at a summary.
    fn drop(&mut self) {
        if let Some(w) = self.writer.take() {
            let _ = w.into_inner().into_inner();
        }
    }
}
