#include "base/npy.h"

#include <algorithm>
#include <cstring>
#include <optional>
#include <limits>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"

namespace erpo::base {
namespace {

constexpr char kMagic[] = "\x93NUMPY";
// Arrays larger than this are refused on read (2^31 elements; 16 GiB of doubles).
constexpr int64_t kMaxElements = int64_t{1} << 31;

absl::Status Bad(absl::string_view what) {
  return absl::InvalidArgumentError(absl::StrCat("not a readable .npy array: ", what));
}

// The value of `key` in NumPy's header dict (a Python literal), up to the next top-level comma
// or brace; quotes kept.
std::optional<std::string> HeaderValue(absl::string_view header, absl::string_view key) {
  for (const char quote : {'\'', '"'}) {
    const std::string needle = absl::StrCat(std::string(1, quote), key, std::string(1, quote));
    size_t at = header.find(needle);
    if (at == absl::string_view::npos) continue;
    at = header.find(':', at + needle.size());
    if (at == absl::string_view::npos) return std::nullopt;
    size_t end = at + 1;
    int depth = 0;
    for (; end < header.size(); ++end) {
      const char c = header[end];
      if (c == '(') ++depth;
      if (c == ')') --depth;
      if (depth == 0 && (c == ',' || c == '}')) break;
    }
    return std::string(absl::StripAsciiWhitespace(header.substr(at + 1, end - at - 1)));
  }
  return std::nullopt;
}

template <typename T>
T Load(const char* p) {
  T value;
  std::memcpy(&value, p, sizeof(T));  // the machine is little-endian, as the data
  return value;
}

template <typename T>
std::string Bytes(const std::vector<T>& values) {
  std::string out(values.size() * sizeof(T), '\0');
  if (!values.empty()) std::memcpy(out.data(), values.data(), out.size());
  return out;
}

void AppendUtf8(uint32_t c, std::string* out) {
  if (c < 0x80) {
    out->push_back(static_cast<char>(c));
  } else if (c < 0x800) {
    out->push_back(static_cast<char>(0xC0 | (c >> 6)));
    out->push_back(static_cast<char>(0x80 | (c & 0x3F)));
  } else if (c < 0x10000) {
    out->push_back(static_cast<char>(0xE0 | (c >> 12)));
    out->push_back(static_cast<char>(0x80 | ((c >> 6) & 0x3F)));
    out->push_back(static_cast<char>(0x80 | (c & 0x3F)));
  } else {
    out->push_back(static_cast<char>(0xF0 | (c >> 18)));
    out->push_back(static_cast<char>(0x80 | ((c >> 12) & 0x3F)));
    out->push_back(static_cast<char>(0x80 | ((c >> 6) & 0x3F)));
    out->push_back(static_cast<char>(0x80 | (c & 0x3F)));
  }
}

// UTF-8 to code points; invalid bytes become U+FFFD.
std::vector<uint32_t> CodePoints(absl::string_view s) {
  std::vector<uint32_t> out;
  for (size_t i = 0; i < s.size();) {
    const auto b = static_cast<unsigned char>(s[i]);
    const int extra = b < 0x80 ? 0 : (b >> 5) == 6 ? 1 : (b >> 4) == 14 ? 2 : (b >> 3) == 30 ? 3 : -1;
    if (extra < 0 || i + extra >= s.size()) {
      out.push_back(0xFFFD);
      ++i;
      continue;
    }
    uint32_t c = extra == 0 ? b : b & (0x3F >> extra);
    for (int k = 1; k <= extra; ++k) c = (c << 6) | (static_cast<unsigned char>(s[i + k]) & 0x3F);
    out.push_back(c);
    i += static_cast<size_t>(extra) + 1;
  }
  return out;
}

}  // namespace

int64_t NpyArray::size() const {
  int64_t n = 1;
  for (const int64_t d : shape) n *= d;
  return n;
}

std::string NpyDescr(const NpyArray& array) {
  switch (array.type) {
    case NpyType::kFloat64: return "<f8";
    case NpyType::kFloat32: return "<f4";
    case NpyType::kInt64: return "<i8";
    case NpyType::kInt32: return "<i4";
    case NpyType::kUInt8: return "|u1";
    case NpyType::kBool: return "|b1";
    case NpyType::kUnicode: return absl::StrCat("<U", array.item_size / 4);
  }
  return "?";
}

absl::StatusOr<NpyArray> ParseNpy(absl::string_view bytes) {
  if (bytes.size() < 10 || bytes.substr(0, 6) != absl::string_view(kMagic, 6)) return Bad("no .npy magic");
  const int major = static_cast<unsigned char>(bytes[6]);
  size_t header_length = 0;
  size_t header_start = 0;
  if (major == 1) {
    header_length = Load<uint16_t>(bytes.data() + 8);
    header_start = 10;
  } else if (major == 2 || major == 3) {
    if (bytes.size() < 12) return Bad("truncated header");
    header_length = Load<uint32_t>(bytes.data() + 8);
    header_start = 12;
  } else {
    return Bad(absl::StrCat("version ", major, " (1 to 3 are read)"));
  }
  if (header_length > bytes.size() - header_start) return Bad("truncated header");
  const absl::string_view header = bytes.substr(header_start, header_length);

  NpyArray array;
  const auto descr = HeaderValue(header, "descr");
  if (!descr || descr->size() < 4) return Bad("the header has no dtype ('descr')");
  const std::string dtype = descr->substr(1, descr->size() - 2);  // drop the quotes
  const char order = dtype[0];
  const std::string kind = dtype.substr(1);
  if (order == '>') return Bad(absl::StrCat("big-endian dtype '", dtype, "'; save little-endian data"));
  if (order != '<' && order != '|' && order != '=') return Bad(absl::StrCat("dtype '", dtype, "'"));
  if (kind == "f8") {
    array.type = NpyType::kFloat64, array.item_size = 8;
  } else if (kind == "f4") {
    array.type = NpyType::kFloat32, array.item_size = 4;
  } else if (kind == "i8") {
    array.type = NpyType::kInt64, array.item_size = 8;
  } else if (kind == "i4") {
    array.type = NpyType::kInt32, array.item_size = 4;
  } else if (kind == "u1") {
    array.type = NpyType::kUInt8, array.item_size = 1;
  } else if (kind == "b1") {
    array.type = NpyType::kBool, array.item_size = 1;
  } else if (kind[0] == 'U') {
    int64_t chars = 0;
    if (!absl::SimpleAtoi(kind.substr(1), &chars) || chars < 1 || chars > 4096) {
      return Bad(absl::StrCat("dtype '", dtype, "'"));
    }
    array.type = NpyType::kUnicode, array.item_size = 4 * chars;
  } else {
    return Bad(absl::StrCat("dtype '", dtype,
                            "' (read: float64, float32, int64, int32, uint8, bool, unicode strings)"));
  }
  const auto fortran = HeaderValue(header, "fortran_order");
  if (fortran && *fortran == "True") return Bad("Fortran order; save in C order (np.ascontiguousarray)");
  const auto shape = HeaderValue(header, "shape");
  if (!shape || shape->size() < 2 || shape->front() != '(' || shape->back() != ')') {
    return Bad("the header has no shape");
  }
  for (absl::string_view dim : absl::StrSplit(shape->substr(1, shape->size() - 2), ',', absl::SkipWhitespace())) {
    int64_t d = 0;
    if (!absl::SimpleAtoi(absl::StripAsciiWhitespace(dim), &d) || d < 0) return Bad(absl::StrCat("shape ", *shape));
    if (d > 0 && array.size() > kMaxElements / d) return Bad(absl::StrCat("shape ", *shape, " is too large"));
    array.shape.push_back(d);
  }
  const size_t data_start = header_start + header_length;
  const int64_t want = array.size() * array.item_size;
  if (static_cast<int64_t>(bytes.size() - data_start) != want) {
    return Bad(absl::StrCat("the data has ", bytes.size() - data_start, " bytes; dtype '", dtype, "' and shape ",
                            *shape, " need ", want));
  }
  array.data = std::string(bytes.substr(data_start));
  return array;
}

std::string FormatNpy(const NpyArray& array) { return FormatNpyHeader(array) + array.data; }

std::string FormatNpyHeader(const NpyArray& array) {
  std::string shape = "(";
  for (size_t i = 0; i < array.shape.size(); ++i) absl::StrAppend(&shape, i ? ", " : "", array.shape[i]);
  if (array.shape.size() == 1) shape += ",";
  shape += ")";
  std::string header =
      absl::StrCat("{'descr': '", NpyDescr(array), "', 'fortran_order': False, 'shape': ", shape, ", }");
  // Magic (6) + version (2) + length (2) + header + '\n' is a multiple of 64 (NPY 1.0).
  const size_t unpadded = 10 + header.size() + 1;
  header.append((64 - unpadded % 64) % 64, ' ');
  header.push_back('\n');
  std::string out(kMagic, 6);
  out.push_back('\x01');
  out.push_back('\x00');
  const auto length = static_cast<uint16_t>(header.size());
  out.append(reinterpret_cast<const char*>(&length), 2);
  out += header;
  return out;
}

absl::StatusOr<std::vector<double>> NpyToDoubles(const NpyArray& array) {
  std::vector<double> out(static_cast<size_t>(array.size()));
  const char* p = array.data.data();
  for (size_t i = 0; i < out.size(); ++i, p += array.item_size) {
    switch (array.type) {
      case NpyType::kFloat64: out[i] = Load<double>(p); break;
      case NpyType::kFloat32: out[i] = Load<float>(p); break;
      case NpyType::kInt64: out[i] = static_cast<double>(Load<int64_t>(p)); break;
      case NpyType::kInt32: out[i] = Load<int32_t>(p); break;
      case NpyType::kUInt8:
      case NpyType::kBool: out[i] = static_cast<unsigned char>(*p); break;
      case NpyType::kUnicode: return absl::InvalidArgumentError("an array of strings where numbers are expected");
    }
  }
  return out;
}

absl::StatusOr<std::vector<int64_t>> NpyToInts(const NpyArray& array) {
  std::vector<int64_t> out(static_cast<size_t>(array.size()));
  const char* p = array.data.data();
  for (size_t i = 0; i < out.size(); ++i, p += array.item_size) {
    switch (array.type) {
      case NpyType::kInt64: out[i] = Load<int64_t>(p); break;
      case NpyType::kInt32: out[i] = Load<int32_t>(p); break;
      case NpyType::kUInt8:
      case NpyType::kBool: out[i] = static_cast<unsigned char>(*p); break;
      default:
        return absl::InvalidArgumentError(
            absl::StrCat("dtype '", NpyDescr(array), "' where integers are expected (int64, int32, uint8 or bool)"));
    }
  }
  return out;
}

absl::StatusOr<std::vector<std::string>> NpyToStrings(const NpyArray& array) {
  if (array.type != NpyType::kUnicode) {
    return absl::InvalidArgumentError(
        absl::StrCat("dtype '", NpyDescr(array), "' where strings are expected (a numpy unicode array, '<U')"));
  }
  std::vector<std::string> out(static_cast<size_t>(array.size()));
  const int64_t chars = array.item_size / 4;
  for (size_t i = 0; i < out.size(); ++i) {
    const char* p = array.data.data() + static_cast<int64_t>(i) * array.item_size;
    for (int64_t k = 0; k < chars; ++k) {
      const auto c = Load<uint32_t>(p + 4 * k);
      if (c == 0) break;
      AppendUtf8(c > 0x10FFFF ? 0xFFFD : c, &out[i]);
    }
  }
  return out;
}

NpyArray NpyOfDoubles(const std::vector<double>& values, std::vector<int64_t> shape) {
  return NpyArray{NpyType::kFloat64, 8, std::move(shape), Bytes(values)};
}
NpyArray NpyOfFloats(const std::vector<float>& values, std::vector<int64_t> shape) {
  return NpyArray{NpyType::kFloat32, 4, std::move(shape), Bytes(values)};
}
NpyArray NpyOfInts(const std::vector<int64_t>& values, std::vector<int64_t> shape) {
  return NpyArray{NpyType::kInt64, 8, std::move(shape), Bytes(values)};
}
NpyArray NpyOfBools(const std::vector<uint8_t>& values, std::vector<int64_t> shape) {
  std::vector<uint8_t> bits(values.size());
  for (size_t i = 0; i < values.size(); ++i) bits[i] = values[i] != 0;
  return NpyArray{NpyType::kBool, 1, std::move(shape), Bytes(bits)};
}
NpyArray NpyOfStrings(const std::vector<std::string>& values) {
  std::vector<std::vector<uint32_t>> points;
  size_t width = 1;
  for (const std::string& v : values) {
    points.push_back(CodePoints(v));
    width = std::max(width, points.back().size());
  }
  std::vector<uint32_t> flat(values.size() * width, 0);
  for (size_t i = 0; i < points.size(); ++i) std::copy(points[i].begin(), points[i].end(), flat.begin() + i * width);
  return NpyArray{NpyType::kUnicode, static_cast<int64_t>(4 * width), {static_cast<int64_t>(values.size())}, Bytes(flat)};
}

}  // namespace erpo::base
