# Fill a shadow YADE lib dir (DST) with links to Debian's yade-double libraries and Python modules (SRC),
# so that `YADE_PREFIX=<prefix> yade-double` boots Debian's YADE and also loads our plugin placed in DST.
file(MAKE_DIRECTORY ${DST})
file(GLOB libs RELATIVE ${SRC} ${SRC}/lib*.so)
foreach(lib ${libs} py)
  if(NOT EXISTS ${DST}/${lib})
    file(CREATE_LINK ${SRC}/${lib} ${DST}/${lib} SYMBOLIC)
  endif()
endforeach()
