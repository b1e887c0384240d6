#include "base/file_write.h"

#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

#include "absl/strings/str_cat.h"

namespace erpo::base {

absl::Status WriteFileWhole(const std::string& path, absl::string_view bytes) {
  absl::StatusOr<std::unique_ptr<FileWriter>> writer = FileWriter::Open(path);
  if (!writer.ok()) return writer.status();
  if (absl::Status st = (*writer)->Append(bytes); !st.ok()) return st;
  return (*writer)->Commit();
}

absl::StatusOr<std::unique_ptr<FileWriter>> FileWriter::Open(const std::string& path) {
  std::string temp = absl::StrCat(path, ".tmp.", getpid());
  std::FILE* file = std::fopen(temp.c_str(), "wb");
  if (file == nullptr) return absl::UnavailableError(absl::StrCat("cannot write ", path, ": ", std::strerror(errno)));
  return std::unique_ptr<FileWriter>(new FileWriter(path, std::move(temp), file));
}

FileWriter::~FileWriter() {
  if (file_ == nullptr) return;
  std::fclose(file_);
  std::remove(temp_.c_str());
}

absl::Status FileWriter::Append(absl::string_view bytes) {
  if (file_ == nullptr) return absl::FailedPreconditionError(absl::StrCat(path_, " is already written"));
  if (!bytes.empty() && std::fwrite(bytes.data(), 1, bytes.size(), file_) != bytes.size()) {
    return absl::UnavailableError(absl::StrCat("cannot write ", path_, " (disk full?)"));
  }
  return absl::OkStatus();
}

absl::Status FileWriter::Commit() {
  if (file_ == nullptr) return absl::FailedPreconditionError(absl::StrCat(path_, " is already written"));
  const bool closed = std::fclose(file_) == 0;
  file_ = nullptr;
  if (!closed) {
    std::remove(temp_.c_str());
    return absl::UnavailableError(absl::StrCat("cannot write ", path_, " (disk full?)"));
  }
  if (std::rename(temp_.c_str(), path_.c_str()) != 0) {
    const std::string reason = std::strerror(errno);
    std::remove(temp_.c_str());
    return absl::UnavailableError(absl::StrCat("cannot write ", path_, ": ", reason));
  }
  return absl::OkStatus();
}

}  // namespace erpo::base
