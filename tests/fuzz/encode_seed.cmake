# cmake -DPROTOC=... -DPROTO_DIR=... -DPROTO=erpo/v1/x.proto -DMESSAGE=erpo.v1.X -DINPUT=a.txtpb
#       -DOUTPUT=a.bin -P encode_seed.cmake
# Encodes a text-format seed as the binary message a fuzz target parses.
execute_process(COMMAND ${PROTOC} --encode=${MESSAGE} -I${PROTO_DIR} ${PROTO}
                INPUT_FILE ${INPUT} OUTPUT_FILE ${OUTPUT} RESULT_VARIABLE result)
if(NOT result EQUAL 0)
  file(REMOVE ${OUTPUT})
  message(FATAL_ERROR "protoc --encode=${MESSAGE} failed on ${INPUT}")
endif()
