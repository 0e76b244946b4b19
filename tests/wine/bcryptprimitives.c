/* Stand-in for Windows' bcryptprimitives.dll, which Wine 8 lacks and Rust's std imports for
 * ProcessPrng: the test places it beside cosim.exe so the Windows build runs under Wine. */
#include <windows.h>
#include <ntsecapi.h>

BOOL WINAPI ProcessPrng(PBYTE data, SIZE_T len) { return RtlGenRandom(data, (ULONG)len); }
