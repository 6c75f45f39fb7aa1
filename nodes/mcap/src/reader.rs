//! Reading recordings as a stream, one record at a time, so a recording of any length
//! replays in constant memory. A file that ends early (a crash, a kill, a full disk) is
//! read up to its last complete message and reported as truncated; anything else that is
//! wrong is an error naming the file.

use crate::format;
use gradeflow_core::tensor::TensorHeader;
use mcap::records::{MessageHeader, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader};
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::rc::Rc;

/// A recording that cannot be read, or is corrupt.
#[derive(Debug, thiserror::Error)]
#[error("{}: {message}", path.display())]
pub struct ReadError {
    /// The recording.
    pub path: PathBuf,
    /// What went wrong.
    pub message: String,
}

/// A channel of a recording, as its channel record declares it.
#[derive(Debug, Clone)]
pub struct ChannelInfo {
    /// Its id in the file.
    pub id: u16,
    /// Its topic: the port (`node/output`) for tensors, `/node/output/kind` for views.
    pub topic: String,
    /// How its messages are encoded.
    pub message_encoding: String,
    /// Its schema's name.
    pub schema_name: String,
    /// The channel's metadata (`port`, `dtype`, `shape` for tensors).
    pub metadata: BTreeMap<String, String>,
}

impl ChannelInfo {
    /// A channel of gradeflow tensors (rather than a Foxglove view).
    pub fn is_tensor(&self) -> bool {
        self.message_encoding == format::TENSOR_MESSAGE_ENCODING
    }
}

/// One message of a recording.
pub struct Message {
    /// The channel it was written on.
    pub channel: Rc<ChannelInfo>,
    /// Its MCAP header: channel, sequence, log and publish time.
    pub header: MessageHeader,
    /// Its bytes.
    pub data: Vec<u8>,
}

impl Message {
    /// The tensor this message holds (header, payload), for tensor channels.
    pub fn tensor(&self) -> Result<(TensorHeader, &[u8]), String> {
        if !self.channel.is_tensor() {
            return Err(format!(
                "topic {:?} holds {:?} messages, not tensors",
                self.channel.topic, self.channel.message_encoding
            ));
        }
        format::decode(&self.data)
    }
}

/// A record of a recording that a reader hands out.
pub enum Item {
    /// A message.
    Message(Message),
    /// An attachment (the recorded graph).
    Attachment {
        /// Its name.
        name: String,
        /// Its bytes.
        data: Vec<u8>,
    },
    /// A metadata record (the recorder's summary).
    Metadata(mcap::records::Metadata),
}

/// A recording read as a stream, one record at a time.
pub struct RecordingReader {
    path: PathBuf,
    file: Box<dyn Read>,
    reader: LinearReader,
    schemas: HashMap<u16, String>,
    channels: HashMap<u16, Rc<ChannelInfo>>,
    messages: u64,
    truncated: Option<String>,
    done: bool,
}

impl RecordingReader {
    /// Open the recording at `path`.
    pub fn open(path: &Path) -> Result<RecordingReader, ReadError> {
        let file = File::open(path).map_err(|e| ReadError {
            path: path.to_path_buf(),
            message: format!("cannot open: {e}"),
        })?;
        Ok(RecordingReader::new(path, file))
    }

    /// A recording read from any byte stream; `name` is what errors call it.
    pub fn new(name: &Path, bytes: impl Read + 'static) -> RecordingReader {
        RecordingReader {
            path: name.to_path_buf(),
            file: Box::new(bytes),
            reader: LinearReader::new(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            messages: 0,
            truncated: None,
            done: false,
        }
    }

    /// The recording's path (or name).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Channels seen so far (a recorder declares all of them before its first message).
    pub fn channels(&self) -> impl Iterator<Item = &ChannelInfo> {
        self.channels.values().map(|c| &**c)
    }

    /// Messages read so far.
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// Why the file ended before its footer, once the end is reached.
    pub fn truncated(&self) -> Option<&str> {
        self.truncated.as_deref()
    }

    fn err(&self, message: String) -> ReadError {
        ReadError {
            path: self.path.clone(),
            message,
        }
    }

    /// The next message, attachment or metadata record; `None` at the end of the file.
    pub fn next_item(&mut self) -> Result<Option<Item>, ReadError> {
        while !self.done {
            let event = match self.reader.next_event() {
                None => {
                    self.done = true;
                    break;
                }
                Some(Ok(e)) => e,
                Some(Err(mcap::McapError::UnexpectedEof)) => {
                    self.done = true;
                    self.truncated = Some(format!(
                        "the file ends inside a record or before its footer (an interrupted \
                         recording); read up to its last complete message, {} messages",
                        self.messages
                    ));
                    break;
                }
                Some(Err(e)) => {
                    let e = format!("corrupt after {} messages: {e}", self.messages);
                    return Err(self.err(e));
                }
            };
            let (opcode, body) = match event {
                LinearReadEvent::ReadRequest(n) => {
                    let buf = self.reader.insert(n);
                    let read = self.file.read(buf).map_err(|e| ReadError {
                        path: self.path.clone(),
                        message: format!("cannot read: {e}"),
                    })?;
                    self.reader.notify_read(read);
                    continue;
                }
                LinearReadEvent::Record { opcode, data } => (opcode, data),
            };
            let record = match mcap::parse_record(opcode, body) {
                Ok(r) => r,
                Err(e) => {
                    let e = format!("bad record after {} messages: {e}", self.messages);
                    return Err(self.err(e));
                }
            };
            match record {
                Record::Schema { header, .. } => {
                    self.schemas.insert(header.id, header.name);
                }
                Record::Channel(c) => {
                    let info = ChannelInfo {
                        id: c.id,
                        schema_name: self.schemas.get(&c.schema_id).cloned().unwrap_or_default(),
                        topic: c.topic,
                        message_encoding: c.message_encoding,
                        metadata: c.metadata,
                    };
                    self.channels.insert(c.id, Rc::new(info));
                }
                Record::Message { header, data } => {
                    let Some(channel) = self.channels.get(&header.channel_id).cloned() else {
                        let e = format!(
                            "message on channel {} before its channel record",
                            header.channel_id
                        );
                        return Err(self.err(e));
                    };
                    self.messages += 1;
                    return Ok(Some(Item::Message(Message {
                        channel,
                        header,
                        data: data.into_owned(),
                    })));
                }
                Record::Attachment { header, data, .. } => {
                    return Ok(Some(Item::Attachment {
                        name: header.name,
                        data: data.into_owned(),
                    }));
                }
                Record::Metadata(m) => return Ok(Some(Item::Metadata(m))),
                _ => {}
            }
        }
        Ok(None)
    }

    /// The next message; attachments and metadata are skipped.
    pub fn next_message(&mut self) -> Result<Option<Message>, ReadError> {
        loop {
            match self.next_item()? {
                Some(Item::Message(m)) => return Ok(Some(m)),
                Some(_) => continue,
                None => return Ok(None),
            }
        }
    }
}

/// The graph attached to a recording, read from its start (the recorder attaches it before
/// the first message).
pub fn recorded_graph(path: &Path) -> Result<Option<String>, ReadError> {
    let mut r = RecordingReader::open(path)?;
    while let Some(item) = r.next_item()? {
        match item {
            Item::Attachment { name, data } if name == format::GRAPH_ATTACHMENT => {
                return String::from_utf8(data).map(Some).map_err(|_| ReadError {
                    path: path.to_path_buf(),
                    message: "the graph attachment is not UTF-8".into(),
                });
            }
            Item::Message(_) => break,
            _ => {}
        }
    }
    Ok(None)
}

/// Topics of the recording's tensor channels, read from its start.
pub fn recorded_ports(path: &Path) -> Result<Vec<ChannelInfo>, ReadError> {
    let mut r = RecordingReader::open(path)?;
    // Channels are declared before the first message.
    r.next_message()?;
    let mut out: Vec<ChannelInfo> = r.channels().filter(|c| c.is_tensor()).cloned().collect();
    out.sort_by(|a, b| a.topic.cmp(&b.topic));
    Ok(out)
}
