# cache_tag.cmake -DOUT=header "-DSOURCES=a;b;..." — writes
# #define GAP_CACHE_TAG "<16 hex>", the SHA-256 over the SHA-256s of the
# core sources. test_gap_dem names its DEM cache files with it, so a build
# of changed physics never reads results of the old one.
set(all "")
foreach(f ${SOURCES})
  file(SHA256 ${f} h)
  string(APPEND all "${h}")
endforeach()
string(SHA256 tag "${all}")
string(SUBSTRING "${tag}" 0 16 tag)
set(text "#define GAP_CACHE_TAG \"${tag}\"\n")
if(EXISTS ${OUT})
  file(READ ${OUT} old)
  if(old STREQUAL text)
    return()
  endif()
endif()
file(WRITE ${OUT} "${text}")
