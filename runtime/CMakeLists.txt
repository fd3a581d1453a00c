# runtime/: store or mesh -> particles -> pixels. The brick cache, field sampling, particle
# system and renderers arrive with issues 3 and 4; nothing is built here yet.
