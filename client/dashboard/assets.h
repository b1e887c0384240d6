#ifndef ERPO_CLIENT_DASHBOARD_ASSETS_H_
#define ERPO_CLIENT_DASHBOARD_ASSETS_H_

#include <string_view>

namespace erpo::client::dashboard {

// One file of the page, compiled in from client/dashboard/assets/ (embed_assets.cmake).
struct Asset {
  std::string_view bytes;
  std::string_view content_type;  // from the file's extension
};

// The file at `path` ("index.html", "dashboard.js", ...), if the page has one.
const Asset* FindAsset(std::string_view path);

namespace internal {
// The generated table (dashboard_assets.cc, by cmake/embed_files.cmake).
struct EmbeddedFile {
  const char* path;
  const unsigned char* data;
  unsigned long size;
};
extern const EmbeddedFile kAssets[];
extern const unsigned long kNumAssets;
}  // namespace internal

}  // namespace erpo::client::dashboard

#endif  // ERPO_CLIENT_DASHBOARD_ASSETS_H_
