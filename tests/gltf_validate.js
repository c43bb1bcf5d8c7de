// tests/gltf_validate.js - validates glTF files with the Khronos glTF validator (npm package gltf-validator).
//   node tests/gltf_validate.js FILE.gltf|FILE.glb...
// Exit 0: every file has 0 errors (warnings and infos are printed); 1: errors; 77: the validator is not
// installed (npm install gltf-validator, then NODE_PATH=<that folder>/node_modules), so ctest skips.
'use strict';
const fs = require('fs');
const path = require('path');
let validator;
try {
  validator = require('gltf-validator');
} catch (e) {
  console.log('gltf-validator not found (npm install gltf-validator; NODE_PATH=.../node_modules): skipped');
  process.exit(77);
}

async function main(files) {
  let failed = 0;
  for (const f of files) {
    const data = new Uint8Array(fs.readFileSync(f));
    const report = await validator.validateBytes(data, {
      uri: path.basename(f),
      maxIssues: 100,
      externalResourceFunction: () => Promise.reject(new Error('bpc writes no external resources')),
    });
    const i = report.issues;
    console.log(`${f}: ${i.numErrors} errors, ${i.numWarnings} warnings, ${i.numInfos} infos, ${i.numHints} hints` +
                ` (validator ${report.validatorVersion})`);
    for (const m of i.messages) console.log(`  ${['error', 'warning', 'info', 'hint'][m.severity]} ${m.code} ${m.pointer || ''}: ${m.message}`);
    const info = report.info || {};
    console.log(`  animations ${info.animationCount}, skins ${info.hasSkins}, draw calls ${info.drawCallCount},` +
                ` vertices ${info.totalVertexCount}, generator ${info.generator}`);
    if (i.numErrors > 0 || info.animationCount !== 1 || !info.hasSkins) failed++;
  }
  return failed;
}

main(process.argv.slice(2)).then((failed) => process.exit(failed ? 1 : 0), (e) => {
  console.error(e);
  process.exit(1);
});
