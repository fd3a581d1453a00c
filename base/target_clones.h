// KINVIS_CLONE_FOR_AVX2: compile a hot function twice, for AVX2 and for the x86-64 baseline,
// and pick one at load time (GCC target_clones). KINVIS_CLONE_FOR_AVX512 adds a third clone
// for AVX-512, for loops written sixteen lanes wide. No FMA: contraction would make results
// depend on the CPU.
//
// Under ThreadSanitizer the attribute is dropped: GCC instruments the clones' resolvers, which
// run during relocation, before the TSan runtime has started, and the program crashes before
// main. Clang (the fuzz preset's compiler) builds the baseline alone: clang 14 clones no
// function templates.
#pragma once

#if defined(__SANITIZE_THREAD__) || defined(__clang__)
#define KINVIS_CLONE_FOR_AVX2
#define KINVIS_CLONE_FOR_AVX512
#else
#define KINVIS_CLONE_FOR_AVX2 __attribute__((target_clones("avx2", "default")))
#define KINVIS_CLONE_FOR_AVX512 __attribute__((target_clones("avx512f", "avx2", "default")))
#endif
