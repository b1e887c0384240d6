#ifndef ERPO_BASE_NPY_H_
#define ERPO_BASE_NPY_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace erpo::base {

// NumPy's .npy format (version 1.0 to 3.0 read, 1.0 written): little-endian numbers, booleans
// and fixed-width unicode strings, C order. Enough for policy tables and table environments;
// no object arrays, no big-endian data, no Fortran order.
enum class NpyType { kFloat64, kFloat32, kInt64, kInt32, kUInt8, kBool, kUnicode };

struct NpyArray {
  NpyType type = NpyType::kFloat64;
  int64_t item_size = 8;        // bytes an element (unicode: 4 x its characters)
  std::vector<int64_t> shape;   // empty: a 0-d array (one element)
  std::string data;             // size() * item_size bytes, C order

  int64_t size() const;         // elements
};

// Errors say what is wrong with the header or the data size.
absl::StatusOr<NpyArray> ParseNpy(absl::string_view bytes);
std::string FormatNpy(const NpyArray& array);
// FormatNpy's header alone (of the array's type and shape; its data is ignored), for a writer
// that streams the data after it.
std::string FormatNpyHeader(const NpyArray& array);

// Conversions. ToDoubles takes any number or boolean type; ToInts integers and booleans only;
// ToStrings unicode only (UTF-32 to UTF-8, trailing NULs dropped). Errors name the dtype found.
absl::StatusOr<std::vector<double>> NpyToDoubles(const NpyArray& array);
absl::StatusOr<std::vector<int64_t>> NpyToInts(const NpyArray& array);
absl::StatusOr<std::vector<std::string>> NpyToStrings(const NpyArray& array);
NpyArray NpyOfDoubles(const std::vector<double>& values, std::vector<int64_t> shape);
NpyArray NpyOfFloats(const std::vector<float>& values, std::vector<int64_t> shape);
NpyArray NpyOfInts(const std::vector<int64_t>& values, std::vector<int64_t> shape);
NpyArray NpyOfBools(const std::vector<uint8_t>& values, std::vector<int64_t> shape);
NpyArray NpyOfStrings(const std::vector<std::string>& values);  // 1-d, UTF-8 in

// The dtype as NumPy spells it ("<f8", "|b1", "<U12").
std::string NpyDescr(const NpyArray& array);

}  // namespace erpo::base

#endif  // ERPO_BASE_NPY_H_
