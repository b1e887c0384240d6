#include "base/zip_archive.h"

#include <cstring>

#include "absl/strings/str_cat.h"
#include "zlib.h"

namespace erpo::base {
namespace {

constexpr uint32_t kLocalHeader = 0x04034b50;
constexpr uint32_t kCentralHeader = 0x02014b50;
constexpr uint32_t kEndOfDirectory = 0x06054b50;
constexpr uint32_t kZip64EndOfDirectory = 0x06064b50;
constexpr uint32_t kZip64Locator = 0x07064b50;
constexpr uint16_t kZip64Extra = 0x0001;
constexpr uint16_t kStored = 0;
constexpr uint16_t kDeflated = 8;
// Unix, zip 2.0, and mode 0644: what Python's zipfile writes, so that erpo and the Python client
// (python/erpo) write a table as the same bytes, hence the same upload digest.
constexpr uint16_t kMadeBy = 0x0314;
constexpr uint32_t kFileMode = 0644u << 16;
// 1980-01-01 00:00 in DOS time: what the writer stamps on every member.
constexpr uint16_t kDosDate = (0 << 9) | (1 << 5) | 1;

absl::Status Bad(absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat("not a readable zip (.npz) archive: ", what));
}

template <typename T>
T Load(absl::string_view bytes, size_t at) {
  T value;
  std::memcpy(&value, bytes.data() + at, sizeof(T));
  return value;
}

template <typename T>
void Store(T value, std::string* out) {
  out->append(reinterpret_cast<const char*>(&value), sizeof(T));
}

uint32_t Crc32(absl::string_view data) {
  uLong crc = crc32(0L, Z_NULL, 0);
  // zlib takes uInt lengths: feed it in pieces.
  for (size_t at = 0; at < data.size(); at += size_t{1} << 30) {
    const size_t n = std::min(data.size() - at, size_t{1} << 30);
    crc = crc32(crc, reinterpret_cast<const Bytef*>(data.data() + at), static_cast<uInt>(n));
  }
  return static_cast<uint32_t>(crc);
}

absl::StatusOr<std::string> Inflate(absl::string_view compressed, uint64_t size) {
  std::string out(size, '\0');
  z_stream stream{};
  if (inflateInit2(&stream, -MAX_WBITS) != Z_OK) return Bad("cannot start zlib");
  stream.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(compressed.data()));
  stream.avail_in = static_cast<uInt>(compressed.size());
  stream.next_out = reinterpret_cast<Bytef*>(out.data());
  stream.avail_out = static_cast<uInt>(size);
  const int rc = inflate(&stream, Z_FINISH);
  const uint64_t written = stream.total_out;
  inflateEnd(&stream);
  if (rc != Z_STREAM_END || written != size) return Bad("a member's compressed data is corrupt");
  return out;
}

}  // namespace

bool LooksLikeZip(absl::string_view bytes) {
  return bytes.size() >= 4 && Load<uint32_t>(bytes, 0) == kLocalHeader;
}

absl::StatusOr<std::vector<ZipMember>> ReadZipArchive(absl::string_view bytes, int64_t max_member_bytes) {
  if (bytes.size() < 22) return Bad("too short");
  // The end-of-directory record: the last 22 bytes, or before a comment of up to 64 KiB.
  size_t end = std::string::npos;
  for (size_t at = bytes.size() - 22;; --at) {
    if (Load<uint32_t>(bytes, at) == kEndOfDirectory) {
      end = at;
      break;
    }
    if (at == 0 || bytes.size() - at > 22 + 0xFFFF) break;
  }
  if (end == std::string::npos) return Bad("no end-of-directory record");
  if (Load<uint16_t>(bytes, end + 4) != 0 || Load<uint16_t>(bytes, end + 6) != 0) return Bad("a multi-disk archive");
  uint64_t entries = Load<uint16_t>(bytes, end + 10);
  uint64_t directory_size = Load<uint32_t>(bytes, end + 12);
  uint64_t directory_offset = Load<uint32_t>(bytes, end + 16);
  if ((entries == 0xFFFF || directory_size == 0xFFFFFFFF || directory_offset == 0xFFFFFFFF) && end >= 20 &&
      Load<uint32_t>(bytes, end - 20) == kZip64Locator) {
    const uint64_t record = Load<uint64_t>(bytes, end - 20 + 8);
    if (record > bytes.size() - 56 || Load<uint32_t>(bytes, record) != kZip64EndOfDirectory) {
      return Bad("a broken zip64 end-of-directory record");
    }
    entries = Load<uint64_t>(bytes, record + 32);
    directory_size = Load<uint64_t>(bytes, record + 40);
    directory_offset = Load<uint64_t>(bytes, record + 48);
  }
  if (directory_offset > bytes.size() || directory_size > bytes.size() - directory_offset) {
    return Bad("the directory lies outside the file (truncated?)");
  }

  std::vector<ZipMember> members;
  size_t at = directory_offset;
  for (uint64_t i = 0; i < entries; ++i) {
    if (at + 46 > bytes.size() || Load<uint32_t>(bytes, at) != kCentralHeader) return Bad("a broken directory entry");
    const uint16_t flags = Load<uint16_t>(bytes, at + 8);
    const uint16_t method = Load<uint16_t>(bytes, at + 10);
    const uint32_t crc = Load<uint32_t>(bytes, at + 16);
    uint64_t compressed_size = Load<uint32_t>(bytes, at + 20);
    uint64_t size = Load<uint32_t>(bytes, at + 24);
    const uint16_t name_length = Load<uint16_t>(bytes, at + 28);
    const uint16_t extra_length = Load<uint16_t>(bytes, at + 30);
    const uint16_t comment_length = Load<uint16_t>(bytes, at + 32);
    uint64_t local = Load<uint32_t>(bytes, at + 42);
    if (at + 46 + name_length + extra_length + comment_length > bytes.size()) return Bad("a broken directory entry");
    ZipMember member;
    member.name = std::string(bytes.substr(at + 46, name_length));
    // Zip64: the 64-bit values replace, in this order, those saturated at 0xFFFFFFFF.
    for (size_t e = at + 46 + name_length; e + 4 <= at + 46 + name_length + extra_length;) {
      const uint16_t id = Load<uint16_t>(bytes, e);
      const uint16_t length = Load<uint16_t>(bytes, e + 2);
      if (id == kZip64Extra) {
        size_t field = e + 4;
        const size_t field_end = field + length;
        auto take = [&](uint64_t* value) {
          if (*value == 0xFFFFFFFF && field + 8 <= field_end) {
            *value = Load<uint64_t>(bytes, field);
            field += 8;
          }
        };
        take(&size);
        take(&compressed_size);
        take(&local);
      }
      e += 4 + length;
    }
    at += 46 + name_length + extra_length + comment_length;
    if ((flags & 1) != 0) return Bad(absl::StrCat("member '", member.name, "' is encrypted"));
    if (method != kStored && method != kDeflated) {
      return Bad(absl::StrCat("member '", member.name, "' uses compression method ", method,
                              " (stored and deflate are read)"));
    }
    if (static_cast<int64_t>(size) > max_member_bytes || size > (uint64_t{1} << 40)) {
      return Bad(absl::StrCat("member '", member.name, "' has ", size, " bytes, over the limit of ", max_member_bytes));
    }
    if (local + 30 > bytes.size() || Load<uint32_t>(bytes, local) != kLocalHeader) {
      return Bad(absl::StrCat("member '", member.name, "' has no local header"));
    }
    const size_t data_at = local + 30 + Load<uint16_t>(bytes, local + 26) + Load<uint16_t>(bytes, local + 28);
    if (data_at > bytes.size() || compressed_size > bytes.size() - data_at) {
      return Bad(absl::StrCat("member '", member.name, "' is truncated"));
    }
    const absl::string_view raw = bytes.substr(data_at, compressed_size);
    if (method == kStored) {
      if (compressed_size != size) return Bad(absl::StrCat("member '", member.name, "' has inconsistent sizes"));
      member.data = std::string(raw);
    } else {
      auto inflated = Inflate(raw, size);
      if (!inflated.ok()) return inflated.status();
      member.data = *std::move(inflated);
    }
    if (Crc32(member.data) != crc) return Bad(absl::StrCat("member '", member.name, "' fails its CRC-32 check"));
    members.push_back(std::move(member));
  }
  return members;
}

std::string WriteZipArchive(const std::vector<ZipMember>& members) {
  std::string out;
  std::string directory;
  for (const ZipMember& m : members) {
    const uint32_t crc = Crc32(m.data);
    const auto size = static_cast<uint32_t>(m.data.size());
    const auto name_length = static_cast<uint16_t>(m.name.size());
    const auto offset = static_cast<uint32_t>(out.size());
    Store<uint32_t>(kLocalHeader, &out);
    Store<uint16_t>(20, &out);  // version needed
    Store<uint16_t>(0, &out);   // flags
    Store<uint16_t>(kStored, &out);
    Store<uint16_t>(0, &out);   // time
    Store<uint16_t>(kDosDate, &out);
    Store<uint32_t>(crc, &out);
    Store<uint32_t>(size, &out);
    Store<uint32_t>(size, &out);
    Store<uint16_t>(name_length, &out);
    Store<uint16_t>(0, &out);   // extra
    out += m.name;
    out += m.data;

    Store<uint32_t>(kCentralHeader, &directory);
    Store<uint16_t>(kMadeBy, &directory);
    Store<uint16_t>(20, &directory);  // version needed
    Store<uint16_t>(0, &directory);
    Store<uint16_t>(kStored, &directory);
    Store<uint16_t>(0, &directory);
    Store<uint16_t>(kDosDate, &directory);
    Store<uint32_t>(crc, &directory);
    Store<uint32_t>(size, &directory);
    Store<uint32_t>(size, &directory);
    Store<uint16_t>(name_length, &directory);
    Store<uint16_t>(0, &directory);   // extra
    Store<uint16_t>(0, &directory);   // comment
    Store<uint16_t>(0, &directory);   // disk
    Store<uint16_t>(0, &directory);   // internal attributes
    Store<uint32_t>(kFileMode, &directory);
    Store<uint32_t>(offset, &directory);
    directory += m.name;
  }
  const auto directory_offset = static_cast<uint32_t>(out.size());
  out += directory;
  Store<uint32_t>(kEndOfDirectory, &out);
  Store<uint16_t>(0, &out);
  Store<uint16_t>(0, &out);
  Store<uint16_t>(static_cast<uint16_t>(members.size()), &out);
  Store<uint16_t>(static_cast<uint16_t>(members.size()), &out);
  Store<uint32_t>(static_cast<uint32_t>(directory.size()), &out);
  Store<uint32_t>(directory_offset, &out);
  Store<uint16_t>(0, &out);  // comment
  return out;
}

}  // namespace erpo::base
