//! One pass over the records of an MCAP file: channels and schemas remembered, the messages of
//! the wanted topic handed to a visitor, every length checked against what is left.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::{Progress, RECORD_LENGTH_LIMIT};
use crate::input::{BagErrorKind, ReadError, ReadErrorKind, TopicList};

/// Longest topic, type or frame name kept for messages (longer ones are cut, marked `…`): the
/// names come from the file, and a compressed chunk can hold megabytes of them.
pub(super) const MAX_NAME_BYTES: usize = 256;
/// Largest ratio of a chunk's declared uncompressed size to its compressed size that is believed
/// (above a 16 MiB floor): rosbag2's pose topics compress by far less, and a corrupt size must not
/// make a tiny file allocate [`RECORD_LENGTH_LIMIT`].
pub(super) const MAX_COMPRESSION_RATIO: usize = 1024;

/// A channel as the reader needs it.
pub(super) struct ChannelInfo {
    /// The topic, cut to [`MAX_NAME_BYTES`] (for messages).
    pub(super) topic: String,
    pub(super) type_name: Option<String>,
    pub(super) encoding: String,
    /// The topic, in full, is the one asked for.
    pub(super) wanted: bool,
}

/// A failure while scanning one file: of the container, or one the visitor returned.
pub(super) enum ScanError {
    /// The MCAP reader failed.
    Mcap(mcap::McapError),
    /// Reading the file failed.
    Io(std::io::Error),
    /// A channel problem.
    Channel(String),
    /// The visitor's error, already complete.
    Visitor(Box<ReadError>),
}

impl ScanError {
    /// The error, naming `file` and `topic` when known.
    pub(super) fn into_read_error(self, file: &Path, at: Option<&Progress<'_>>) -> ReadError {
        let (topic, message, log_time) = match at {
            Some(p) => (Some(p.topic_arg), (p.index > 0).then_some(p.index), p.last_log_time_ns),
            None => (None, None, None),
        };
        let context = match at {
            None => "",
            Some(p) if p.index > 0 => " after this message",
            Some(_) => " before the topic's first message",
        };
        match self {
            ScanError::Mcap(error) => {
                let mut reason = match &error {
                    mcap::McapError::BadMagic => {
                        "not an MCAP file (it does not start with the MCAP magic bytes)".into()
                    }
                    other => other.to_string(),
                };
                if matches!(error, mcap::McapError::UnexpectedEof) {
                    reason.push_str(
                        " (the file is cut short; a recording that was stopped abruptly can be repaired with `mcap recover`)",
                    );
                }
                ReadError::in_bag(file, topic, message, log_time, BagErrorKind::Mcap { context, reason })
            }
            ScanError::Io(error) => ReadError::in_bag(file, topic, message, log_time, ReadErrorKind::Io { error }),
            ScanError::Channel(what) => {
                ReadError::in_bag(file, topic, message, log_time, BagErrorKind::BadChannel(what))
            }
            ScanError::Visitor(e) => *e,
        }
    }
}

/// Reads every record of one MCAP file: records each channel's topic and type in `topics`, and
/// hands the messages of channels named `wanted` to `visit` with their log time, in file order.
///
/// Chunks are opened here rather than by the `mcap` reader: mcap 0.26's linear reader subtracts
/// without a check when a record inside an *uncompressed* chunk claims more bytes than the chunk
/// has (a panic in debug builds, a wrapped counter in release). Uncompressed chunks are walked
/// by [`each_record`], with bounds checks; compressed ones go back through a `LinearReader` of
/// their own, whose decompressing path checks its lengths against [`RECORD_LENGTH_LIMIT`].
pub(super) fn scan(
    file: &Path,
    topics: &mut TopicList,
    wanted: Option<&str>,
    visit: impl FnMut(&ChannelInfo, u64, &[u8]) -> Result<(), ReadError>,
) -> Result<(), ScanError> {
    let handle = File::open(file).map_err(ScanError::Io)?;
    // No record is longer than the file: a corrupt length in a small file allocates nothing big.
    let file_len = handle.metadata().map_or(u64::MAX, |m| m.len());
    let limit = usize::try_from(file_len).map_or(RECORD_LENGTH_LIMIT, |n| n.min(RECORD_LENGTH_LIMIT));
    let source = BufReader::with_capacity(1 << 16, handle);
    let options = LinearReaderOptions::default().with_emit_chunks(true).with_record_length_limit(limit);
    let mut scanner = Scanner { topics, wanted, visit, schemas: HashMap::new(), channels: HashMap::new() };
    drive(LinearReader::new_with_options(options), source, &mut |opcode, data| {
        if opcode != op::CHUNK {
            return scanner.record(opcode, data);
        }
        let Record::Chunk { header, data: records } = mcap::parse_record(op::CHUNK, data).map_err(ScanError::Mcap)?
        else {
            return Ok(());
        };
        if header.compression.is_empty() {
            if header.uncompressed_crc != 0 {
                let calculated = crc32fast::hash(&records);
                if calculated != header.uncompressed_crc {
                    return Err(ScanError::Mcap(mcap::McapError::BadChunkCrc {
                        saved: header.uncompressed_crc,
                        calculated,
                    }));
                }
            }
            return each_record(&records, &mut |opcode, data| scanner.record(opcode, data));
        }
        // The chunk record alone, as a stream of one record, for a reader that decompresses it.
        let len = u64::try_from(data.len()).map_err(|_| ScanError::Mcap(mcap::McapError::UnexpectedEoc))?;
        let prefix: [u8; 9] = {
            let mut p = [op::CHUNK; 9];
            p[1..].copy_from_slice(&len.to_le_bytes());
            p
        };
        let believed = data.len().saturating_mul(MAX_COMPRESSION_RATIO).max(16 << 20);
        let options = LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(believed.min(RECORD_LENGTH_LIMIT));
        drive(LinearReader::new_with_options(options), prefix.chain(data), &mut |opcode, data| {
            scanner.record(opcode, data)
        })
    })
}

/// What is done with each record of a stream: `(opcode, body)`.
pub(super) type OnRecord<'a> = dyn FnMut(u8, &[u8]) -> Result<(), ScanError> + 'a;

/// Feeds `source` to `reader` and hands each record to `on_record`.
pub(super) fn drive(
    mut reader: LinearReader,
    mut source: impl Read,
    on_record: &mut OnRecord<'_>,
) -> Result<(), ScanError> {
    while let Some(event) = reader.next_event() {
        match event.map_err(ScanError::Mcap)? {
            LinearReadEvent::ReadRequest(need) => {
                let read = loop {
                    match source.read(reader.insert(need)) {
                        Ok(n) => break n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        Err(e) => return Err(ScanError::Io(e)),
                    }
                };
                reader.notify_read(read);
            }
            LinearReadEvent::Record { opcode, data } => on_record(opcode, data)?,
        }
    }
    Ok(())
}

/// Walks the records of an uncompressed chunk (`opcode: u8, length: u64 LE, body`), checking
/// every length against what is left.
pub(super) fn each_record(mut records: &[u8], on_record: &mut OnRecord<'_>) -> Result<(), ScanError> {
    while let Some((&[opcode], rest)) = records.split_first_chunk::<1>() {
        let cut = || ScanError::Mcap(mcap::McapError::UnexpectedEoc);
        let (len, rest) = rest.split_first_chunk::<8>().ok_or_else(cut)?;
        let len = usize::try_from(u64::from_le_bytes(*len)).map_err(|_| cut())?;
        if len > rest.len() {
            return Err(cut());
        }
        let (body, rest) = rest.split_at(len);
        on_record(opcode, body)?;
        records = rest;
    }
    Ok(())
}

/// The channel bookkeeping of one file and what to do with its messages.
pub(super) struct Scanner<'t, 'w, V> {
    pub(super) topics: &'t mut TopicList,
    pub(super) wanted: Option<&'w str>,
    pub(super) visit: V,
    pub(super) schemas: HashMap<u16, String>,
    pub(super) channels: HashMap<u16, ChannelInfo>,
}

impl<V: FnMut(&ChannelInfo, u64, &[u8]) -> Result<(), ReadError>> Scanner<'_, '_, V> {
    /// One record outside chunks or inside one.
    pub(super) fn record(&mut self, opcode: u8, data: &[u8]) -> Result<(), ScanError> {
        match opcode {
            op::SCHEMA => {
                if let Record::Schema { header, .. } = mcap::parse_record(op::SCHEMA, data).map_err(ScanError::Mcap)? {
                    self.schemas.insert(header.id, lossy(header.name.as_bytes()));
                }
            }
            op::CHANNEL => {
                let Record::Channel(c) = mcap::parse_record(op::CHANNEL, data).map_err(ScanError::Mcap)? else {
                    return Ok(());
                };
                let type_name = if c.schema_id == 0 { None } else { self.schemas.get(&c.schema_id).cloned() };
                if c.schema_id != 0 && type_name.is_none() {
                    return Err(ScanError::Channel(format!(
                        "channel {} ({}) names schema {}, which no Schema record before it defines",
                        c.id, c.topic, c.schema_id
                    )));
                }
                if let Some(known) = self.channels.get(&c.id) {
                    if known.topic != lossy(c.topic.as_bytes()) || known.type_name != type_name {
                        return Err(ScanError::Channel(format!(
                            "conflicting Channel records for channel {}: {} and {}",
                            c.id, known.topic, c.topic
                        )));
                    }
                    return Ok(());
                }
                let shown = type_name.clone().unwrap_or_else(|| "(no schema)".into());
                let topic = lossy(c.topic.as_bytes());
                self.topics.0.entry(topic.clone()).or_default().insert(shown);
                let wanted = self.wanted.is_some_and(|w| w == c.topic);
                let encoding = lossy(c.message_encoding.as_bytes());
                self.channels.insert(c.id, ChannelInfo { topic, type_name, encoding, wanted });
            }
            op::MESSAGE => {
                if self.wanted.is_none() {
                    return Ok(());
                }
                // The channel id leads the record: skip other topics without parsing them.
                let Some(&id) = data.first_chunk::<2>() else {
                    return Err(ScanError::Mcap(mcap::McapError::UnexpectedEoc));
                };
                let id = u16::from_le_bytes(id);
                let Some(channel) = self.channels.get(&id) else {
                    return Err(ScanError::Channel(format!(
                        "a message on channel {id}, which no Channel record before it defines"
                    )));
                };
                if !channel.wanted {
                    return Ok(());
                }
                if let Record::Message { header, data } =
                    mcap::parse_record(op::MESSAGE, data).map_err(ScanError::Mcap)?
                {
                    (self.visit)(channel, header.log_time, &data).map_err(|e| ScanError::Visitor(Box::new(e)))?;
                }
            }
            _ => {}
        }
        Ok(())
    }
}

/// A name from the file for messages: lossy UTF-8, cut to [`MAX_NAME_BYTES`].
pub(super) fn lossy(bytes: &[u8]) -> String {
    let cut = bytes.len() > MAX_NAME_BYTES;
    let mut name = String::from_utf8_lossy(&bytes[..bytes.len().min(MAX_NAME_BYTES)]).into_owned();
    if cut {
        name.push('…');
    }
    name
}
