// Command mcap_check validates MCAP files: the project's stand-in for `mcap doctor`.
//
// The mcap Go CLI cannot be installed here (the Go module proxy refuses its module), but
// its library github.com/foxglove/mcap/go/mcap is served. This tool walks the file's
// records itself, with exact byte offsets, and checks what a reader relies on:
//
//   - framing: leading and trailing magic, every record inside the file, Header first,
//     DataEnd between the data and the summary section, Footer last;
//   - records: Schema ids not 0, Channels referring to known Schemas, every Message after
//     its Channel, repeated Schema/Channel records identical;
//   - chunks: decompressed size and CRC, only Schema/Channel/Message inside, start and end
//     times equal to the messages' log times, log times in order (a warning, or an error
//     with -strict-order);
//   - message indexes: one per channel that has messages in the chunk, every entry pointing
//     at a Message of that channel with that log time, no message left out;
//   - summary: CRCs of the data section and of the summary (when written), the Footer's
//     offsets, Summary Offset groups covering exactly the records of their opcode, summary
//     Schemas and Channels equal to the data section's, every Chunk / Metadata /
//     Attachment Index pointing at its record with the right length, times and sizes;
//   - statistics: message, schema, channel, chunk, metadata and attachment counts, message
//     counts per channel, first and last log time;
//   - the ros2 profile: message encoding cdr, schema encoding ros2msg or ros2idl;
//   - independent readers: the library's lexer (chunk CRCs), its indexed reader in log-time
//     order and its unindexed reader each read every message.
//
// Usage: mcap_check [-strict-order] [-v] FILE.mcap ...
// Exit status: 0 when no file has errors (warnings allowed), 1 when one has, 2 on misuse.
package main

import (
	"bytes"
	"encoding/binary"
	"errors"
	"flag"
	"fmt"
	"hash/crc32"
	"io"
	"math"
	"os"
	"reflect"
	"sort"

	"github.com/foxglove/mcap/go/mcap"
	"github.com/klauspost/compress/zstd"
	"github.com/pierrec/lz4/v4"
)

// prefixLength is the opcode byte plus the uint64 record length before each record body.
const prefixLength = 9

// footerBodyLength is summary_start, summary_offset_start (uint64) and summary_crc (uint32).
const footerBodyLength = 20

// record is one record of the file (or of a chunk's records) and where it sits.
type record struct {
	op     mcap.OpCode
	offset uint64 // of the opcode byte
	body   []byte
}

func (r record) end() uint64 { return r.offset + prefixLength + uint64(len(r.body)) }

// nextRecord frames the record at offset, or says why it cannot.
func nextRecord(data []byte, offset uint64) (record, error) {
	if uint64(len(data))-offset < prefixLength {
		return record{}, fmt.Errorf("%d bytes at offset %d cannot hold a record header",
			uint64(len(data))-offset, offset)
	}
	length := binary.LittleEndian.Uint64(data[offset+1:])
	start := offset + prefixLength
	if length > uint64(len(data))-start {
		return record{}, fmt.Errorf("record (opcode 0x%02x) at offset %d claims %d bytes, "+
			"only %d remain", data[offset], offset, length, uint64(len(data))-start)
	}
	return record{mcap.OpCode(data[offset]), offset, data[start : start+length]}, nil
}

// parse runs a library parser, turning a panic on malformed input into an error.
func parse[T any](what string, body []byte, parser func([]byte) (T, error)) (result T, err error) {
	defer func() {
		if recovered := recover(); recovered != nil {
			err = fmt.Errorf("malformed %s: %v", what, recovered)
		}
	}()
	result, err = parser(body)
	if err != nil {
		err = fmt.Errorf("malformed %s: %w", what, err)
	}
	return result, err
}

// indexedMessage is a message's place in its chunk's decompressed records.
type indexedMessage struct {
	offset  uint64
	logTime uint64
}

// chunkSeen is what the data section says about one chunk.
type chunkSeen struct {
	record        record
	chunk         *mcap.Chunk
	messages      map[uint16][]indexedMessage // by channel
	indexOffsets  map[uint16]uint64           // offset of each channel's message index
	indexesLength uint64                      // bytes of the message indexes after it
	broken        bool                        // unreadable: its indexes cannot be checked
}

// checker holds one file and what has been learnt about it.
type checker struct {
	data        []byte
	strictOrder bool
	errors      []string
	warnings    []string

	profile          string
	schemas          map[uint16]*mcap.Schema
	channels         map[uint16]*mcap.Channel
	chunks           map[uint64]*chunkSeen
	chunkOrder       []uint64
	metadata         map[uint64]record
	attachments      map[uint64]record
	messageCount     uint64
	channelCounts    map[uint16]uint64
	firstLog         uint64
	lastLog          uint64
	latestLog        uint64
	dataEnd          *record
	summaryStart     uint64
	summaryRecords   []record
	footer           *record
	statistics       *mcap.Statistics
	summarySchemas   map[uint16]bool
	summaryChannels  map[uint16]bool
	chunkIndexes     []*mcap.ChunkIndex
	metadataIndexes  []*mcap.MetadataIndex
	attachmentIndex  []*mcap.AttachmentIndex
	summaryOffsets   []*mcap.SummaryOffset
	topLevelMessages uint64
}

func newChecker(data []byte, strictOrder bool) *checker {
	return &checker{
		data: data, strictOrder: strictOrder,
		schemas: map[uint16]*mcap.Schema{}, channels: map[uint16]*mcap.Channel{},
		chunks: map[uint64]*chunkSeen{}, metadata: map[uint64]record{},
		attachments: map[uint64]record{}, channelCounts: map[uint16]uint64{},
		firstLog: math.MaxUint64, summarySchemas: map[uint16]bool{},
		summaryChannels: map[uint16]bool{},
	}
}

func (c *checker) fail(format string, args ...any) {
	c.errors = append(c.errors, fmt.Sprintf(format, args...))
}

func (c *checker) warn(format string, args ...any) {
	c.warnings = append(c.warnings, fmt.Sprintf(format, args...))
}

// check runs every check; the findings are in c.errors and c.warnings.
func (c *checker) check() {
	magic := uint64(len(mcap.Magic))
	if uint64(len(c.data)) < magic || !bytes.Equal(c.data[:magic], mcap.Magic) {
		c.fail("the file does not start with the MCAP magic")
		return
	}
	c.walkFile(magic)
	c.checkSummary()
	c.checkStatistics()
	c.readWithLibrary()
}

// walkFile visits every top-level record from offset to the end of the file.
func (c *checker) walkFile(offset uint64) {
	var lastChunk *chunkSeen
	first := true
	for offset < uint64(len(c.data)) && c.footer == nil {
		rec, err := nextRecord(c.data, offset)
		if err != nil {
			c.fail("%v (a truncated file: was the writer killed?)", err)
			return
		}
		if first && rec.op != mcap.OpHeader {
			c.fail("the first record is opcode 0x%02x, not a Header", byte(rec.op))
		}
		first = false
		if rec.op == mcap.OpMessageIndex {
			c.messageIndex(rec, lastChunk)
		} else {
			lastChunk = nil
			if c.dataEnd == nil {
				lastChunk = c.dataRecord(rec)
			} else {
				c.summaryRecord(rec)
			}
		}
		offset = rec.end()
	}
	if c.footer != nil {
		c.checkTrailingMagic(offset)
	}
	if c.dataEnd == nil {
		c.fail("no DataEnd record: the data section is unfinished (writer killed?)")
	}
	if c.footer == nil {
		c.fail("no Footer record: the file has no summary (writer killed?)")
	}
}

func (c *checker) checkTrailingMagic(offset uint64) {
	rest := c.data[offset:]
	if !bytes.Equal(rest, mcap.Magic) {
		c.fail("after the Footer at %d: %d bytes that are not exactly the closing magic",
			c.footer.offset, len(rest))
	}
}

// dataRecord handles one record of the data section; it returns the chunk it opened.
func (c *checker) dataRecord(rec record) *chunkSeen {
	switch rec.op {
	case mcap.OpHeader:
		if rec.offset != uint64(len(mcap.Magic)) {
			c.fail("a second Header at offset %d", rec.offset)
			return nil
		}
		header, err := parse("Header", rec.body, mcap.ParseHeader)
		if err != nil {
			c.fail("%v", err)
			return nil
		}
		c.profile = header.Profile
		if header.Library == "" {
			c.warn("the Header names no library")
		}
		if header.Profile != "" && header.Profile != "ros1" && header.Profile != "ros2" {
			c.warn("the Header profile %q is not a well-known profile", header.Profile)
		}
	case mcap.OpSchema, mcap.OpChannel, mcap.OpMessage:
		c.definitionOrMessage(rec, "the data section", nil)
	case mcap.OpChunk:
		return c.chunk(rec)
	case mcap.OpAttachment:
		c.attachment(rec)
	case mcap.OpMetadata:
		if _, err := parse("Metadata", rec.body, mcap.ParseMetadata); err != nil {
			c.fail("at offset %d: %v", rec.offset, err)
		}
		c.metadata[rec.offset] = rec
	case mcap.OpDataEnd:
		c.finishDataSection(rec)
	default:
		c.fail("a record with opcode 0x%02x at offset %d does not belong in the data section",
			byte(rec.op), rec.offset)
	}
	return nil
}

// definitionOrMessage checks a Schema, Channel or Message record, top level or in a chunk.
func (c *checker) definitionOrMessage(rec record, where string, chunk *chunkSeen) {
	switch rec.op {
	case mcap.OpSchema:
		schema, err := parse("Schema", rec.body, mcap.ParseSchema)
		if err != nil {
			c.fail("%s: %v", where, err)
			return
		}
		c.schema(schema, where)
	case mcap.OpChannel:
		channel, err := parse("Channel", rec.body, mcap.ParseChannel)
		if err != nil {
			c.fail("%s: %v", where, err)
			return
		}
		c.channel(channel, where)
	case mcap.OpMessage:
		message, err := parse("Message", rec.body, mcap.ParseMessage)
		if err != nil {
			c.fail("%s: %v", where, err)
			return
		}
		c.message(message, rec.offset, where, chunk)
	default:
		c.fail("%s: a record with opcode 0x%02x at offset %d (only Schema, Channel and "+
			"Message records belong in a chunk)", where, byte(rec.op), rec.offset)
	}
}

func (c *checker) schema(schema *mcap.Schema, where string) {
	if schema.ID == 0 {
		c.fail("%s: a Schema with the reserved id 0 (%q)", where, schema.Name)
	}
	if schema.Encoding == "" && len(schema.Data) > 0 {
		c.fail("%s: Schema %d has data but no encoding", where, schema.ID)
	}
	if c.profile == "ros2" && schema.Encoding != "ros2msg" && schema.Encoding != "ros2idl" {
		c.fail("%s: Schema %d (%s) has encoding %q; the ros2 profile wants ros2msg or "+
			"ros2idl", where, schema.ID, schema.Name, schema.Encoding)
	}
	if known, ok := c.schemas[schema.ID]; ok {
		if !reflect.DeepEqual(known, schema) {
			c.fail("%s: two different Schema records with id %d (%q, %q)", where, schema.ID,
				known.Name, schema.Name)
		}
		return
	}
	c.schemas[schema.ID] = schema
}

func (c *checker) channel(channel *mcap.Channel, where string) {
	if _, ok := c.schemas[channel.SchemaID]; channel.SchemaID != 0 && !ok {
		c.fail("%s: Channel %d (%s) refers to Schema %d, which no earlier record defines",
			where, channel.ID, channel.Topic, channel.SchemaID)
	}
	if c.profile == "ros2" {
		if channel.MessageEncoding != "cdr" {
			c.fail("%s: Channel %d (%s) has message encoding %q; the ros2 profile wants cdr",
				where, channel.ID, channel.Topic, channel.MessageEncoding)
		}
		if channel.SchemaID == 0 {
			c.fail("%s: Channel %d (%s) has no schema; ros2 messages need one", where,
				channel.ID, channel.Topic)
		}
	}
	if known, ok := c.channels[channel.ID]; ok {
		if !channelsEqual(known, channel) {
			c.fail("%s: two different Channel records with id %d (%s, %s)", where, channel.ID,
				known.Topic, channel.Topic)
		}
		return
	}
	c.channels[channel.ID] = channel
}

// channelsEqual compares two Channel records (a nil and an empty metadata map are equal).
func channelsEqual(a, b *mcap.Channel) bool {
	if a.ID != b.ID || a.SchemaID != b.SchemaID || a.Topic != b.Topic ||
		a.MessageEncoding != b.MessageEncoding || len(a.Metadata) != len(b.Metadata) {
		return false
	}
	for key, value := range a.Metadata {
		if other, ok := b.Metadata[key]; !ok || other != value {
			return false
		}
	}
	return true
}

func (c *checker) message(message *mcap.Message, offset uint64, where string, chunk *chunkSeen) {
	channel, ok := c.channels[message.ChannelID]
	topic := fmt.Sprintf("channel %d", message.ChannelID)
	if !ok {
		c.fail("%s: a Message at offset %d on channel %d, which no earlier Channel record "+
			"defines", where, offset, message.ChannelID)
	} else {
		topic = channel.Topic
	}
	if message.LogTime < c.latestLog {
		text := fmt.Sprintf("%s: a Message on %s logged at %d ns, before the latest log time "+
			"so far (%d ns)", where, topic, message.LogTime, c.latestLog)
		if c.strictOrder {
			c.fail("%s", text)
		} else {
			c.warn("%s", text)
		}
	}
	c.latestLog = max(c.latestLog, message.LogTime)
	c.firstLog = min(c.firstLog, message.LogTime)
	c.lastLog = max(c.lastLog, message.LogTime)
	c.messageCount++
	c.channelCounts[message.ChannelID]++
	if chunk != nil {
		chunk.messages[message.ChannelID] = append(chunk.messages[message.ChannelID],
			indexedMessage{offset, message.LogTime})
	} else {
		c.topLevelMessages++
	}
}

// chunk decompresses a Chunk and checks the records inside it.
func (c *checker) chunk(rec record) *chunkSeen {
	chunk, err := parse("Chunk", rec.body, mcap.ParseChunk)
	if err != nil {
		c.fail("at offset %d: %v", rec.offset, err)
		return nil
	}
	where := fmt.Sprintf("the chunk at offset %d", rec.offset)
	seen := &chunkSeen{record: rec, chunk: chunk, messages: map[uint16][]indexedMessage{},
		indexOffsets: map[uint16]uint64{}, broken: true}
	c.chunks[rec.offset] = seen
	c.chunkOrder = append(c.chunkOrder, rec.offset)
	records, err := decompress(chunk)
	if err != nil {
		c.fail("%s: %v", where, err)
		return seen
	}
	if uint64(len(records)) != chunk.UncompressedSize {
		c.fail("%s: %d bytes decompressed, its header says %d", where, len(records),
			chunk.UncompressedSize)
		return seen
	}
	if crc := crc32.ChecksumIEEE(records); chunk.UncompressedCRC != 0 &&
		crc != chunk.UncompressedCRC {
		c.fail("%s: CRC of the records is %08x, its header says %08x", where, crc,
			chunk.UncompressedCRC)
		return seen
	}
	seen.broken = false
	for offset := uint64(0); offset < uint64(len(records)); {
		inner, err := nextRecord(records, offset)
		if err != nil {
			c.fail("%s: %v", where, err)
			break
		}
		c.definitionOrMessage(inner, where, seen)
		offset = inner.end()
	}
	first, last := uint64(math.MaxUint64), uint64(0)
	for _, messages := range seen.messages {
		for _, message := range messages {
			first, last = min(first, message.logTime), max(last, message.logTime)
		}
	}
	if len(seen.messages) > 0 && (first != chunk.MessageStartTime || last != chunk.MessageEndTime) {
		c.fail("%s: its header gives message times [%d, %d], its messages span [%d, %d]",
			where, chunk.MessageStartTime, chunk.MessageEndTime, first, last)
	}
	return seen
}

func decompress(chunk *mcap.Chunk) ([]byte, error) {
	switch mcap.CompressionFormat(chunk.Compression) {
	case mcap.CompressionNone:
		return chunk.Records, nil
	case mcap.CompressionZSTD:
		decoder, err := zstd.NewReader(bytes.NewReader(chunk.Records))
		if err != nil {
			return nil, fmt.Errorf("zstd: %w", err)
		}
		defer decoder.Close()
		records, err := io.ReadAll(decoder)
		if err != nil {
			return nil, fmt.Errorf("zstd: %w", err)
		}
		return records, nil
	case mcap.CompressionLZ4:
		records, err := io.ReadAll(lz4.NewReader(bytes.NewReader(chunk.Records)))
		if err != nil {
			return nil, fmt.Errorf("lz4: %w", err)
		}
		return records, nil
	}
	return nil, fmt.Errorf("unknown compression %q", chunk.Compression)
}

// messageIndex checks one Message Index record against the chunk before it.
func (c *checker) messageIndex(rec record, chunk *chunkSeen) {
	index, err := parse("MessageIndex", rec.body, mcap.ParseMessageIndex)
	if err != nil {
		c.fail("at offset %d: %v", rec.offset, err)
		return
	}
	if chunk == nil {
		c.fail("a Message Index at offset %d follows no Chunk", rec.offset)
		return
	}
	where := fmt.Sprintf("the Message Index of channel %d after the chunk at offset %d",
		index.ChannelID, chunk.record.offset)
	if _, twice := chunk.indexOffsets[index.ChannelID]; twice {
		c.fail("%s: the chunk has two for this channel", where)
		return
	}
	chunk.indexOffsets[index.ChannelID] = rec.offset
	chunk.indexesLength = rec.end() - chunk.record.end()
	if chunk.broken {
		return // reported once, for the chunk
	}
	messages := chunk.messages[index.ChannelID]
	if len(index.Records) != len(messages) {
		c.fail("%s: %d entries for %d messages", where, len(index.Records), len(messages))
	}
	byOffset := make(map[uint64]uint64, len(messages))
	for _, message := range messages {
		byOffset[message.offset] = message.logTime
	}
	for _, entry := range index.Records {
		logTime, ok := byOffset[entry.Offset]
		switch {
		case !ok:
			c.fail("%s: the entry for offset %d points at no message of this channel", where,
				entry.Offset)
		case logTime != entry.Timestamp:
			c.fail("%s: the entry for offset %d says log time %d, the message has %d", where,
				entry.Offset, entry.Timestamp, logTime)
		}
	}
}

// attachment records an Attachment and checks its CRC (when written).
func (c *checker) attachment(rec record) {
	c.attachments[rec.offset] = rec
	body := rec.body
	if len(body) < 4 {
		c.fail("the Attachment at offset %d is too short", rec.offset)
		return
	}
	stored := binary.LittleEndian.Uint32(body[len(body)-4:])
	if crc := crc32.ChecksumIEEE(body[:len(body)-4]); stored != 0 && crc != stored {
		c.fail("the Attachment at offset %d: CRC %08x, stored %08x", rec.offset, crc, stored)
	}
}

func (c *checker) finishDataSection(rec record) {
	dataEnd, err := parse("DataEnd", rec.body, mcap.ParseDataEnd)
	if err != nil {
		c.fail("%v", err)
		return
	}
	if crc := crc32.ChecksumIEEE(c.data[:rec.offset]); dataEnd.DataSectionCRC != 0 &&
		crc != dataEnd.DataSectionCRC {
		c.fail("data section CRC is %08x, the DataEnd record says %08x", crc,
			dataEnd.DataSectionCRC)
	}
	c.dataEnd = &rec
	c.summaryStart = rec.end()
}

// summaryRecord handles one record after DataEnd.
func (c *checker) summaryRecord(rec record) {
	where := fmt.Sprintf("the summary (offset %d)", rec.offset)
	if rec.op != mcap.OpFooter {
		c.summaryRecords = append(c.summaryRecords, rec)
	}
	var err error
	switch rec.op {
	case mcap.OpSchema:
		var schema *mcap.Schema
		if schema, err = parse("Schema", rec.body, mcap.ParseSchema); err == nil {
			known, ok := c.schemas[schema.ID]
			if !ok || !reflect.DeepEqual(known, schema) {
				c.fail("%s: Schema %d is not the one of the data section", where, schema.ID)
			}
			c.summarySchemas[schema.ID] = true
		}
	case mcap.OpChannel:
		var channel *mcap.Channel
		if channel, err = parse("Channel", rec.body, mcap.ParseChannel); err == nil {
			known, ok := c.channels[channel.ID]
			if !ok || !channelsEqual(known, channel) {
				c.fail("%s: Channel %d (%s) is not the one of the data section", where,
					channel.ID, channel.Topic)
			}
			c.summaryChannels[channel.ID] = true
		}
	case mcap.OpChunkIndex:
		var index *mcap.ChunkIndex
		if index, err = parse("ChunkIndex", rec.body, mcap.ParseChunkIndex); err == nil {
			c.chunkIndexes = append(c.chunkIndexes, index)
		}
	case mcap.OpMetadataIndex:
		var index *mcap.MetadataIndex
		if index, err = parse("MetadataIndex", rec.body, mcap.ParseMetadataIndex); err == nil {
			c.metadataIndexes = append(c.metadataIndexes, index)
		}
	case mcap.OpAttachmentIndex:
		var index *mcap.AttachmentIndex
		if index, err = parse("AttachmentIndex", rec.body, mcap.ParseAttachmentIndex); err == nil {
			c.attachmentIndex = append(c.attachmentIndex, index)
		}
	case mcap.OpStatistics:
		if c.statistics != nil {
			c.fail("%s: a second Statistics record", where)
		}
		c.statistics, err = parse("Statistics", rec.body, mcap.ParseStatistics)
	case mcap.OpSummaryOffset:
		var offset *mcap.SummaryOffset
		if offset, err = parse("SummaryOffset", rec.body, mcap.ParseSummaryOffset); err == nil {
			c.summaryOffsets = append(c.summaryOffsets, offset)
		}
	case mcap.OpFooter:
		c.footer = &rec
	default:
		c.fail("%s: a record with opcode 0x%02x does not belong in the summary", where,
			byte(rec.op))
	}
	if err != nil {
		c.fail("%s: %v", where, err)
	}
}

// checkSummary checks the Footer, the summary offsets and every index against the data.
func (c *checker) checkSummary() {
	if c.footer == nil {
		return
	}
	footer, err := parse("Footer", c.footer.body, mcap.ParseFooter)
	if err != nil || len(c.footer.body) != footerBodyLength {
		c.fail("the Footer is malformed (%d bytes): %v", len(c.footer.body), err)
		return
	}
	c.checkFooter(footer)
	c.checkSummaryOffsets()
	c.checkChunkIndexes()
	c.checkRecordIndexes()
	for id, channel := range c.channels {
		if !c.summaryChannels[id] && c.channelCounts[id] > 0 {
			c.fail("Channel %d (%s) has messages but is missing from the summary", id,
				channel.Topic)
		}
		if channel.SchemaID != 0 && !c.summarySchemas[channel.SchemaID] && c.summaryChannels[id] {
			c.fail("Schema %d of Channel %d (%s) is missing from the summary", channel.SchemaID,
				id, channel.Topic)
		}
	}
}

func (c *checker) checkFooter(footer *mcap.Footer) {
	hasSummary := len(c.summaryRecords) > 0
	switch {
	case hasSummary && footer.SummaryStart != c.summaryStart:
		c.fail("the Footer puts the summary at %d, it starts at %d", footer.SummaryStart,
			c.summaryStart)
	case !hasSummary && footer.SummaryStart != 0:
		c.fail("the Footer puts a summary at %d, there is none", footer.SummaryStart)
	}
	firstOffset := uint64(0)
	for _, rec := range c.summaryRecords {
		if rec.op == mcap.OpSummaryOffset {
			firstOffset = rec.offset
			break
		}
	}
	if footer.SummaryOffsetStart != firstOffset {
		c.fail("the Footer puts the summary offsets at %d, they start at %d",
			footer.SummaryOffsetStart, firstOffset)
	}
	if footer.SummaryCRC != 0 && hasSummary && footer.SummaryStart == c.summaryStart {
		// From the summary's start through the Footer's summary_offset_start field.
		covered := c.data[c.summaryStart : c.footer.offset+prefixLength+16]
		if crc := crc32.ChecksumIEEE(covered); crc != footer.SummaryCRC {
			c.fail("summary CRC is %08x, the Footer says %08x", crc, footer.SummaryCRC)
		}
	}
}

// checkSummaryOffsets: each group spans exactly the summary records of its opcode.
func (c *checker) checkSummaryOffsets() {
	byOpcode := map[mcap.OpCode][]record{}
	for _, rec := range c.summaryRecords {
		if rec.op != mcap.OpSummaryOffset {
			byOpcode[rec.op] = append(byOpcode[rec.op], rec)
		}
	}
	grouped := map[mcap.OpCode]bool{}
	for _, group := range c.summaryOffsets {
		where := fmt.Sprintf("the Summary Offset of opcode 0x%02x", byte(group.GroupOpcode))
		if grouped[group.GroupOpcode] {
			c.fail("%s: two groups for one opcode", where)
			continue
		}
		grouped[group.GroupOpcode] = true
		records := byOpcode[group.GroupOpcode]
		if len(records) == 0 {
			if group.GroupLength != 0 { // an empty group is allowed (mcap-python writes them)
				c.fail("%s: %d bytes long, the summary has no such records", where,
					group.GroupLength)
			}
			continue
		}
		start, end := records[0].offset, records[len(records)-1].end()
		if group.GroupStart != start || group.GroupLength != end-start {
			c.fail("%s: group [%d, +%d), the records span [%d, +%d)", where, group.GroupStart,
				group.GroupLength, start, end-start)
			continue
		}
		for _, rec := range c.summaryRecords {
			if rec.offset >= start && rec.offset < end && rec.op != group.GroupOpcode {
				c.fail("%s: the group holds a record of opcode 0x%02x", where, byte(rec.op))
				break
			}
		}
	}
	if len(c.summaryOffsets) > 0 {
		for op := range byOpcode {
			if !grouped[op] {
				c.warn("summary records of opcode 0x%02x have no Summary Offset", byte(op))
			}
		}
	}
}

// checkChunkIndexes: each Chunk Index describes its chunk; every chunk is indexed.
func (c *checker) checkChunkIndexes() {
	indexed := map[uint64]bool{}
	for _, index := range c.chunkIndexes {
		where := fmt.Sprintf("the Chunk Index of offset %d", index.ChunkStartOffset)
		seen, ok := c.chunks[index.ChunkStartOffset]
		if !ok {
			c.fail("%s: there is no chunk at that offset", where)
			continue
		}
		if indexed[index.ChunkStartOffset] {
			c.fail("%s: the chunk is indexed twice", where)
		}
		indexed[index.ChunkStartOffset] = true
		chunk := seen.chunk
		for _, mismatch := range []struct {
			field         string
			index, actual uint64
		}{
			{"chunk length", index.ChunkLength, seen.record.end() - seen.record.offset},
			{"message start time", index.MessageStartTime, chunk.MessageStartTime},
			{"message end time", index.MessageEndTime, chunk.MessageEndTime},
			{"compressed size", index.CompressedSize, uint64(len(chunk.Records))},
			{"uncompressed size", index.UncompressedSize, chunk.UncompressedSize},
			{"message index length", index.MessageIndexLength, seen.indexesLength},
		} {
			if mismatch.index != mismatch.actual {
				c.fail("%s: %s %d, the chunk has %d", where, mismatch.field, mismatch.index,
					mismatch.actual)
			}
		}
		if string(index.Compression) != chunk.Compression {
			c.fail("%s: compression %q, the chunk has %q", where, index.Compression,
				chunk.Compression)
		}
		if !reflect.DeepEqual(index.MessageIndexOffsets, seen.indexOffsets) &&
			!(len(index.MessageIndexOffsets) == 0 && len(seen.indexOffsets) == 0) {
			c.fail("%s: message index offsets %v, after the chunk they are at %v", where,
				index.MessageIndexOffsets, seen.indexOffsets)
		}
		for channel := range seen.messages {
			if _, ok := seen.indexOffsets[channel]; !ok && !seen.broken {
				c.fail("%s: the chunk's messages on channel %d have no Message Index", where,
					channel)
			}
		}
	}
	unindexed := 0
	for _, offset := range c.chunkOrder {
		if !indexed[offset] {
			unindexed++
		}
	}
	if unindexed > 0 && len(c.chunkIndexes) > 0 {
		c.fail("%d of %d chunks have no Chunk Index", unindexed, len(c.chunkOrder))
	} else if unindexed > 0 {
		c.warn("no Chunk Index: readers must scan the %d chunks", unindexed)
	}
	if c.topLevelMessages > 0 && len(c.chunkIndexes) > 0 {
		c.warn("%d messages outside chunks: indexed readers will not see them",
			c.topLevelMessages)
	}
}

// checkRecordIndexes: Metadata and Attachment Indexes point at their records.
func (c *checker) checkRecordIndexes() {
	check := func(kind string, offset, length uint64, name string, records map[uint64]record,
		nameOf func(record) string) {
		rec, ok := records[offset]
		switch {
		case !ok:
			c.fail("the %s Index %q points at offset %d, where no %s record is", kind, name,
				offset, kind)
		case rec.end()-rec.offset != length:
			c.fail("the %s Index %q gives length %d, the record has %d", kind, name, length,
				rec.end()-rec.offset)
		case nameOf(rec) != name:
			c.fail("the %s Index %q points at the record named %q", kind, name, nameOf(rec))
		}
	}
	metadataName := func(rec record) string {
		if metadata, err := parse("Metadata", rec.body, mcap.ParseMetadata); err == nil {
			return metadata.Name
		}
		return ""
	}
	attachmentName := func(rec record) string {
		if len(rec.body) >= 20 { // log_time, create_time, then the name's uint32 length
			length := uint64(binary.LittleEndian.Uint32(rec.body[16:]))
			if 20+length <= uint64(len(rec.body)) {
				return string(rec.body[20 : 20+length])
			}
		}
		return ""
	}
	for _, index := range c.metadataIndexes {
		check("Metadata", index.Offset, index.Length, index.Name, c.metadata, metadataName)
	}
	for _, index := range c.attachmentIndex {
		check("Attachment", index.Offset, index.Length, index.Name, c.attachments, attachmentName)
	}
	if c.footer != nil && len(c.summaryRecords) > 0 {
		if len(c.metadataIndexes) != len(c.metadata) {
			c.fail("%d Metadata records, %d Metadata Indexes", len(c.metadata),
				len(c.metadataIndexes))
		}
		if len(c.attachmentIndex) != len(c.attachments) {
			c.fail("%d Attachment records, %d Attachment Indexes", len(c.attachments),
				len(c.attachmentIndex))
		}
	}
}

func (c *checker) checkStatistics() {
	stats := c.statistics
	if stats == nil {
		if c.footer != nil {
			c.warn("no Statistics record")
		}
		return
	}
	for _, count := range []struct {
		what          string
		stored, found uint64
	}{
		{"messages", stats.MessageCount, c.messageCount},
		{"schemas", uint64(stats.SchemaCount), uint64(len(c.schemas))},
		{"channels", uint64(stats.ChannelCount), uint64(len(c.channels))},
		{"chunks", uint64(stats.ChunkCount), uint64(len(c.chunks))},
		{"metadata records", uint64(stats.MetadataCount), uint64(len(c.metadata))},
		{"attachments", uint64(stats.AttachmentCount), uint64(len(c.attachments))},
	} {
		if count.stored != count.found {
			c.fail("Statistics count %d %s, the file has %d", count.stored, count.what,
				count.found)
		}
	}
	if c.messageCount > 0 && (stats.MessageStartTime != c.firstLog ||
		stats.MessageEndTime != c.lastLog) {
		c.fail("Statistics give message times [%d, %d], the messages span [%d, %d]",
			stats.MessageStartTime, stats.MessageEndTime, c.firstLog, c.lastLog)
	}
	channels := map[uint16]bool{}
	for id := range stats.ChannelMessageCounts {
		channels[id] = true
	}
	for id := range c.channelCounts {
		channels[id] = true
	}
	for id := range channels {
		if stats.ChannelMessageCounts[id] != c.channelCounts[id] {
			c.fail("Statistics count %d messages on channel %d, the file has %d",
				stats.ChannelMessageCounts[id], id, c.channelCounts[id])
		}
	}
}

// readWithLibrary reads the file with the mcap library's own lexer and readers.
func (c *checker) readWithLibrary() {
	lexer, err := mcap.NewLexer(bytes.NewReader(c.data), &mcap.LexerOptions{
		ValidateChunkCRCs: true})
	if err != nil {
		c.fail("library lexer: %v", err)
		return
	}
	defer lexer.Close()
	lexed := uint64(0)
	for {
		token, _, err := lexer.Next(nil)
		if errors.Is(err, io.EOF) {
			break
		}
		if err != nil {
			if c.footer != nil { // a truncated file was reported already
				c.fail("library lexer: %v", err)
			}
			break
		}
		if token == mcap.TokenMessage {
			lexed++
		}
	}
	if lexed != c.messageCount && c.footer != nil {
		c.fail("the library's lexer found %d messages, this check %d", lexed, c.messageCount)
	}
	if c.footer == nil || len(c.chunkIndexes) == 0 {
		return // no summary to read through
	}
	for _, indexed := range []bool{true, false} {
		name := map[bool]string{true: "indexed", false: "unindexed"}[indexed]
		options := []mcap.ReadOpt{mcap.UsingIndex(indexed)}
		if indexed {
			options = append(options, mcap.InOrder(mcap.LogTimeOrder))
		}
		count, byChannel, err := readAll(c.data, options, indexed)
		if err != nil {
			c.fail("library %s reader: %v", name, err)
			continue
		}
		if count != c.messageCount || !reflect.DeepEqual(byChannel, c.channelCounts) {
			c.fail("library %s reader: %d messages %v, the file has %d %v", name, count,
				byChannel, c.messageCount, c.channelCounts)
		}
	}
}

// readAll counts the messages the library yields (and checks log-time order if ordered).
func readAll(data []byte, options []mcap.ReadOpt, ordered bool) (
	uint64, map[uint16]uint64, error) {
	reader, err := mcap.NewReader(bytes.NewReader(data)) // a reader reads once
	if err != nil {
		return 0, nil, err
	}
	defer reader.Close()
	iterator, err := reader.Messages(options...)
	if err != nil {
		return 0, nil, err
	}
	count, byChannel, previous := uint64(0), map[uint16]uint64{}, uint64(0)
	message := &mcap.Message{}
	for {
		_, channel, next, err := iterator.NextInto(message)
		if errors.Is(err, io.EOF) {
			return count, byChannel, nil
		}
		if err != nil {
			return count, byChannel, err
		}
		if ordered && next.LogTime < previous {
			return count, byChannel, fmt.Errorf("log time %d after %d", next.LogTime, previous)
		}
		previous = next.LogTime
		count++
		byChannel[channel.ID]++
	}
}

// maxPrinted bounds the findings printed per kind (one broken chunk can cause hundreds).
const maxPrinted = 25

// report prints the findings for one file; it returns whether the file is free of errors.
func (c *checker) report(path string, verbose bool) bool {
	for kind, texts := range [][]string{c.warnings, c.errors} {
		label := []string{"warning", "error"}[kind]
		for index, text := range texts {
			if index == maxPrinted {
				fmt.Printf("%s: %s: ... and %d more\n", path, label, len(texts)-maxPrinted)
				break
			}
			fmt.Printf("%s: %s: %s\n", path, label, text)
		}
	}
	if verbose {
		ids := make([]int, 0, len(c.channels))
		for id := range c.channels {
			ids = append(ids, int(id))
		}
		sort.Ints(ids)
		for _, id := range ids {
			channel := c.channels[uint16(id)]
			fmt.Printf("%s: channel %d %s: %d messages\n", path, id, channel.Topic,
				c.channelCounts[uint16(id)])
		}
	}
	if len(c.errors) > 0 {
		fmt.Printf("%s: %d errors, %d warnings\n", path, len(c.errors), len(c.warnings))
		return false
	}
	fmt.Printf("%s: OK: profile %q, %d messages on %d channels in %d chunks, %d warnings\n",
		path, c.profile, c.messageCount, len(c.channels), len(c.chunks), len(c.warnings))
	return true
}

func main() {
	strictOrder := flag.Bool("strict-order", false,
		"messages out of log-time order are errors (default: warnings, as in mcap doctor)")
	verbose := flag.Bool("v", false, "also print the message count of every channel")
	flag.Usage = func() {
		fmt.Fprintf(flag.CommandLine.Output(),
			"usage: mcap_check [-strict-order] [-v] FILE.mcap ...\n"+
				"Checks the structure of MCAP files (a stand-in for `mcap doctor`).\n")
		flag.PrintDefaults()
	}
	flag.Parse()
	if flag.NArg() == 0 {
		flag.Usage()
		os.Exit(2)
	}
	healthy := true
	for _, path := range flag.Args() {
		data, err := os.ReadFile(path)
		if err != nil {
			fmt.Fprintf(os.Stderr, "mcap_check: %v\n", err)
			os.Exit(2)
		}
		c := newChecker(data, *strictOrder)
		c.check()
		healthy = c.report(path, *verbose) && healthy
	}
	if !healthy {
		os.Exit(1)
	}
}
