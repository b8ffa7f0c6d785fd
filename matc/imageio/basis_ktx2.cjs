// matc's bridge to Basis Universal's official Emscripten builds (Binomial's basis_encoder and
// basis_transcoder, as the npm package @loaders.gl/textures ships them in dist/libs), run by
// matc.imageio.ktx2_basis.  It reads a request on stdin and answers on stdout; it opens no file but the
// package's own scripts and wasm, and writes none.
//
//   node basis_ktx2.cjs LIBS   then, on stdin, requests, each a mode byte ("e" or "d"), a 4-byte
//                              little-endian length and that many bytes; each answered on stdout, in turn,
//                              by a status byte (0 done, 1 failed), a 4-byte length and the answer (a
//                              failure's: its message).  Ends at the end of stdin.
//   "e", encode: a 4-byte length, that many bytes of JSON {srgb, alpha, uastcFlags, etc1s, levels: [[w, h]...]},
//                then each level's RGBA bytes, base first.  Answer: for each level a 4-byte length and
//                a .ktx2 of that one level (matc.imageio.ktx2_basis puts them in one file).
//   "d", decode: a .ktx2.  Answer: a 4-byte length, that many bytes of JSON {width, height, levels,
//                uastc, transfer}, then each level transcoded to RGBA, base first.
//
// One process serves a matc run: Basis Universal's tables are made once (~0.6 s), not once a file.  Each
// level is encoded by a BasisEncoder of its own (UASTC LDR 4x4, Zstandard): the encoder's JavaScript
// interface takes no mip levels of the caller's (it makes its own, by another filter) and no key/value pairs.
'use strict';
const fs = require('fs');
const path = require('path');
const vm = require('vm');

async function loadBasis(libs, name) {
  // The package is "type": "module", so its UMD scripts are not require()d: they run as the CommonJS
  // function they were written as, the wasm handed in (Emscripten would fetch it otherwise).
  const file = path.join(libs, `${name}.js`);
  const wrapped = vm.runInThisContext(`(function (exports, module, require, __filename, __dirname) {\n${
    fs.readFileSync(file, 'utf8')}\n})`, { filename: file });
  const mod = { exports: {} };
  wrapped(mod.exports, mod, require, file, libs);
  const basis = await mod.exports({ wasmBinary: fs.readFileSync(path.join(libs, `${name}.wasm`)),
                                    print: (s) => process.stderr.write(`${s}\n`),
                                    printErr: (s) => process.stderr.write(`${s}\n`) });
  basis.initializeBasis();
  return basis;
}

const loaded = {};

function basisOf(libs, name) {
  if (!loaded[name]) loaded[name] = loadBasis(libs, name);
  return loaded[name];
}

function framed(status, body) {
  const head = Buffer.alloc(5);
  head.writeUInt8(status, 0);
  head.writeUInt32LE(body.length, 1);
  return Buffer.concat([head, body]);
}

function encodeLevel(basis, rgba, w, h, req) {
  const enc = new basis.BasisEncoder();
  try {
    enc.setStatusOutput(false);
    enc.setDebug(false);
    enc.setCreateKTX2File(true);
    if (req.etc1s) {                          // bench/bench_ktx2.py's comparison: libktx's defaults
      enc.setUASTC(false);
      enc.setQualityLevel(128);
      enc.setETC1SCompressionLevel(2);
    } else {
      enc.setUASTC(true);
      enc.setPackUASTCFlags(req.uastcFlags);
      enc.setKTX2UASTCSupercompression(true);
    }
    enc.setSRGBOptions(req.srgb);            // perceptual error metric, and the DFD's transfer function
    enc.setMipGen(false);
    enc.setCheckForAlpha(false);
    enc.setForceAlpha(req.alpha);
    enc.setSliceSourceImage(0, rgba, w, h, basis.ldr_image_type.cRGBA32.value);
    const out = new Uint8Array(w * h * 4 * 2 + (1 << 16));   // UASTC is 1 byte a texel before Zstandard
    const size = enc.encode(out);
    if (!size) throw new Error(`Basis Universal could not encode the ${w}x${h} level`);
    return out.slice(0, size);
  } finally {
    enc.delete();
  }
}

async function encode(libs, input) {
  const n = input.readUInt32LE(0);
  const req = JSON.parse(input.subarray(4, 4 + n).toString('utf8'));
  const basis = await basisOf(libs, 'basis_encoder');
  let off = 4 + n;
  const parts = [];
  for (const [w, h] of req.levels) {
    const rgba = new Uint8Array(input.buffer, input.byteOffset + off, w * h * 4);
    off += w * h * 4;
    const one = encodeLevel(basis, rgba, w, h, req);
    const len = Buffer.alloc(4);
    len.writeUInt32LE(one.length, 0);
    parts.push(len, Buffer.from(one));
  }
  return Buffer.concat(parts);
}

async function decode(libs, input) {
  const basis = await basisOf(libs, 'basis_transcoder');
  const file = new basis.KTX2File(new Uint8Array(input));
  try {
    if (!file.isValid() || !file.startTranscoding()) throw new Error('not a KTX 2.0 file Basis Universal transcodes');
    const levels = file.getLevels(), parts = [];
    const rgba32 = basis.transcoder_texture_format.cTFRGBA32.value;
    for (let level = 0; level < levels; level++) {
      const dst = new Uint8Array(file.getImageTranscodedSizeInBytes(level, 0, 0, rgba32));
      if (!file.transcodeImage(dst, level, 0, 0, rgba32, 0, -1, -1)) throw new Error(`level ${level} did not transcode`);
      parts.push(Buffer.from(dst));
    }
    const head = Buffer.from(JSON.stringify({
      width: file.getWidth(), height: file.getHeight(), levels, uastc: file.isUASTC(),
      transfer: file.getDFDTransferFunc() }));
    const len = Buffer.alloc(4);
    len.writeUInt32LE(head.length, 0);
    return Buffer.concat([len, head, ...parts]);
  } finally {
    file.close();
    file.delete();
  }
}

async function serve(libs) {
  const modes = { e: encode, d: decode };
  let chunks = [], have = 0, busy = Promise.resolve();
  process.stdin.on('data', (chunk) => {
    // The chunks are joined once a request is whole (joining at every chunk copied a 2048² request
    // hundreds of times).
    chunks.push(chunk);
    have += chunk.length;
    for (;;) {
      if (have < 5) return;
      if (chunks[0].length < 5) chunks = [Buffer.concat(chunks)];
      const n = chunks[0].readUInt32LE(1);
      if (have < 5 + n) return;
      const all = chunks.length === 1 ? chunks[0] : Buffer.concat(chunks);
      const mode = String.fromCharCode(all[0]), body = all.subarray(5, 5 + n), rest = all.subarray(5 + n);
      chunks = rest.length ? [rest] : [];
      have = rest.length;
      busy = busy.then(() => modes[mode](libs, body))
        .then((answer) => framed(0, answer), (e) => framed(1, Buffer.from(String(e && e.message ? e.message : e))))
        .then((out) => new Promise((resolve) => process.stdout.write(out, resolve)));
    }
  });
}

serve(process.argv[2]);
