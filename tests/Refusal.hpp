// The message of the std::invalid_argument that f() throws, or "no refusal" where it throws none (for the refusal
// tests of the model and the offload): a test asserts on it,
// EXPECT_NE(refusalOf(...).find("what the message must say"), std::string::npos).
#pragma once
#include <stdexcept>
#include <string>

template <class F> std::string refusalOf(F&& f)
{
	try {
		f();
	} catch (const std::invalid_argument& e) {
		return e.what();
	}
	return "no refusal";
}
