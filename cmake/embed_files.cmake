# Writes a C++ source holding the bytes of data files, so a library or binary ships them
# (the environment catalogue, the dashboard's page). The source defines, in NAMESPACE,
#   struct EmbeddedFile { const char* path; const unsigned char* data; unsigned long size; };
#   const EmbeddedFile TABLE[];  const unsigned long COUNT;   (names as given)
# which the user declares the same way. Usage:
#   cmake -DOUTPUT=out.cc -DBASE_DIR=dir -DFILES="a;b" -DNAMESPACE=ns -DTABLE=kFiles -DCOUNT=kNumFiles -P embed_files.cmake
if(NOT FILES)
  message(FATAL_ERROR "embed_files.cmake: no files to embed from ${BASE_DIR}")
endif()
set(body "// Generated from ${BASE_DIR} by cmake/embed_files.cmake. Do not edit.\n")
string(APPEND body "namespace ${NAMESPACE} {\n")
string(APPEND body "struct EmbeddedFile { const char* path; const unsigned char* data; unsigned long size; };\n")
set(table "")
set(index 0)
foreach(file IN LISTS FILES)
  file(READ "${BASE_DIR}/${file}" hex HEX)
  string(LENGTH "${hex}" hex_length)
  math(EXPR size "${hex_length} / 2")
  string(REGEX REPLACE "([0-9a-f][0-9a-f])" "0x\\1," bytes "${hex}")
  string(APPEND body "static const unsigned char kFile${index}[] = {${bytes}0x00};\n")
  string(APPEND table "  {\"${file}\", kFile${index}, ${size}UL},\n")
  math(EXPR index "${index} + 1")
endforeach()
string(APPEND body "extern const EmbeddedFile ${TABLE}[];\nextern const unsigned long ${COUNT};\n")
string(APPEND body "const EmbeddedFile ${TABLE}[] = {\n${table}};\n")
string(APPEND body "const unsigned long ${COUNT} = ${index};\n}  // namespace ${NAMESPACE}\n")
file(WRITE "${OUTPUT}.tmp" "${body}")
file(COPY_FILE "${OUTPUT}.tmp" "${OUTPUT}" ONLY_IF_DIFFERENT)
file(REMOVE "${OUTPUT}.tmp")
