// Writes what real pipelines make of each input glTF file, with glTF-Transform (the library
// behind `gltf-transform quantize` and `gltf-transform meshopt`), into the output folder:
//   NAME-quantize.glb        KHR_mesh_quantization (positions 14 bits, normals 10, uvs 12)
//   NAME-meshopt.glb         the same, then EXT_meshopt_compression with its filters
//   NAME-quantize-float.glb  the quantized file decoded to float (the reference for it)
//   NAME-meshopt-float.glb   the compressed file decoded and dequantized (its reference)
// Vertex order is kept (no reordering), so each file and its reference have the same corners.
// Used by tests/pipelines.rs:  node tests/pipelines.mjs OUT_DIR IN.glb...
import path from 'node:path';
import { NodeIO } from '@gltf-transform/core';
import { ALL_EXTENSIONS, EXTMeshoptCompression } from '@gltf-transform/extensions';
import { dequantize, quantize } from '@gltf-transform/functions';
import { MeshoptDecoder, MeshoptEncoder } from 'meshoptimizer';

await Promise.all([MeshoptDecoder.ready, MeshoptEncoder.ready]);
const io = new NodeIO()
  .registerExtensions(ALL_EXTENSIONS)
  .registerDependencies({ 'meshopt.decoder': MeshoptDecoder, 'meshopt.encoder': MeshoptEncoder });

/** The file at `input` decoded to plain floats: compression dropped, quantization undone. */
async function asFloat(input, output) {
  const doc = await io.read(input);
  for (const extension of doc.getRoot().listExtensionsUsed()) {
    if (extension.extensionName.endsWith('meshopt_compression')) extension.dispose();
  }
  await doc.transform(dequantize());
  await io.write(output, doc);
}

const [outDir, ...inputs] = process.argv.slice(2);
for (const input of inputs) {
  const name = path.basename(input).replace(/\.(glb|gltf)$/, '');
  const quantized = path.join(outDir, `${name}-quantize.glb`);
  const doc = await io.read(input);
  await doc.transform(quantize());
  await io.write(quantized, doc);
  doc.createExtension(EXTMeshoptCompression)
    .setRequired(true)
    .setEncoderOptions({ method: EXTMeshoptCompression.EncoderMethod.FILTER });
  const compressed = path.join(outDir, `${name}-meshopt.glb`);
  await io.write(compressed, doc);
  await asFloat(quantized, path.join(outDir, `${name}-quantize-float.glb`));
  await asFloat(compressed, path.join(outDir, `${name}-meshopt-float.glb`));
}
